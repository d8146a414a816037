# A rate-damped deployment hinge and a latch: the study-3 hardware family's choice (the default).
#
# docs/calibration.md, part 3: the search of docs/calibration_plan_3.md over the ranges below,
# fitted on the paper's S01 and S08 only, chosen by the plan's rule (the best-ranked candidate
# that passed the direct guards: the design point's neighbours lock 0.5 s before their end, a
# later end changes under 5 % of the grid's statuses). A progressive rotary damper acting over
# the last 132 deg of the stroke slows the wing, driven by the spring and the side wind, before a
# latch of structural stiffness (0.55 deg under 18 N m) holds it aligned.
# `mars-deploy presets` lists every preset; `--preset hardware` lays this one over the defaults.
hinges:
  lock: {model: latch}                  # a priori (plan 3, section 2)
  absorber:
    law: progressive_damper             # a priori: c = c_max x^p over the last stroke_deg
    stroke_deg: 132.2                   # calibrated (study 3, range 30-180)
    c_max_Nms_per_rad: 2.383            # calibrated (study 3, range 0.1-5)
    exponent: 2.527                     # calibrated (study 3, range 0-3)
  latch:
    stiffness_Nm_per_rad: 1866.0        # calibrated (study 3, range 1031-5000)
    damping_ratio: 0.1                  # a priori
    damping_ramp_deg: 0.2               # a priori
gust: {model: steady, axis: inertial}   # a priori (plan 3, section 1, from plan 2)
evaluation: {load_factor: aero_normal}  # a priori
robustness: {difference: forward, step_sigma: 0.674}  # a priori
aero: {table_file: flat_plate_360_gentle.csv, sideslip: crossflow}  # a priori
