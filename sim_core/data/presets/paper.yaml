# A compliant stop whose torque is the hinge reaction moment: the study-3 paper family's choice.
#
# docs/calibration.md, part 3: the search of docs/calibration_plan_3.md over the ranges below,
# fitted on the paper's S01 and S08 only, chosen by the plan's rule (the best-ranked candidate
# that passed the direct guards). One soft two-sided spring-damper about 180 deg absorbs the
# arrival and holds the wing: the paper's reading of its hinge moment, at a physical cost that
# docs/calibration.md states: at the design point the left wing swings 91 deg past aligned on
# arrival, and both ride about 24 deg beyond aligned in flight (the 18 N m limit moment would
# bend the stop by 125 deg). A model of the paper's numbers, not a hinge one would build.
# `mars-deploy presets` lists every preset; `--preset paper` lays this one over the defaults.
hinges:
  lock: {model: linear_stop}            # a priori (plan 3, section 2)
  absorber: {law: none}                 # a priori: the stop alone
  stop:
    stiffness_Nm_per_rad: 8.256         # calibrated (study 3, range 5-60)
    damping_ratio: 0.0367               # calibrated (study 3, range 0.02-0.5)
    damping_ramp_deg: 1.0               # a priori
gust: {model: steady, axis: inertial}   # a priori (plan 3, section 1, from plan 2)
evaluation: {load_factor: aero_normal}  # a priori
robustness: {difference: forward, step_sigma: 0.674}  # a priori
aero: {table_file: flat_plate_360_gentle.csv, sideslip: crossflow}  # a priori
