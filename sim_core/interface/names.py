"""Names used across the simulation, the graph, the recordings and the reports, each defined once."""

from __future__ import annotations

# the bodies (the paper's A, B, C) and the wings; hinge j carries body j + 1
BODY_NAMES = ("A", "B", "C")  # A centre body, B right wing, C left wing
WING_NAMES = ("right", "left")  # hinge 0 carries B (right wing), hinge 1 carries C (left wing)

# the status of one evaluated run (evaluation.status_of): all limits met with margin, a margin
# below zero somewhere inside the deployment window, or a run that did not deploy
SUCCESS, DANGER, FAILURE = "success", "danger", "failure"
STATUSES = (SUCCESS, DANGER, FAILURE)

# why a run failed (evaluation.failure_cause; the rule is in sim_core.evaluation): a wing still
# deploying when the run ended (the end decided), a wing held folded or stopped short by the air,
# a wing whose hinge was never released, the right tip touching the left wing, the integration
# diverging (or the model raising); "unknown" where the run does not say (a store made before the
# causes were recorded, a verdict without the wings' end state)
STILL_MOVING = "still moving at the end"
HELD_BY_AIR = "held by the air"
NOT_RELEASED = "not released"
TIPS_IN_CONTACT = "tips in contact"
NUMERICAL = "numerical"
UNKNOWN_CAUSE = "unknown"
FAILURE_CAUSES = (
    STILL_MOVING,
    HELD_BY_AIR,
    NOT_RELEASED,
    TIPS_IN_CONTACT,
    NUMERICAL,
    UNKNOWN_CAUSE,
)

# the three evaluated items (Eq. 13 margins): load factor, hinge reaction moment, centre-wing
# bending (Eq. 15)
MARGIN_NAMES = ("load_factor", "hinge_moment", "wing_bending")

# event kinds: what a run reports on /deployment/events and in SimulationResult.events
RELEASE = "release"  # a wing's hinge released (the command took effect)
LOCK = "lock"  # a free wing reached 180 deg and locked
CONTACT = "contact"  # the right wing's tip touched the left wing: the run ends
DIVERGED = "diverged"  # the state became non-finite or the step size collapsed: the run ends
STARTED, FINISHED = "started", "finished"  # first and last event of a recording
LIMIT_VIOLATED = "limit violated"  # shown by the viewer where a margin drops below zero
RUN_ENDING = (CONTACT, DIVERGED)

# failure texts (a run's ``failure``; the evaluation's ``failure_reason``)
CONTACT_FAILURE = "wing contact: right wing tip touched the left wing"
DIVERGED_FAILURE = "numerical divergence"


def failure_text(kind: str, detail: str = "") -> str | None:
    """The failure text a run-ending event gives its run (None for any other event)."""
    if kind == CONTACT:
        return CONTACT_FAILURE
    if kind == DIVERGED:
        return detail or DIVERGED_FAILURE
    return None


# what ends a scenario without a verdict (an error, never a physical outcome): the flight
# software raised or issued an impossible command, gave no answer in time, a node of the graph
# died, the scenario ran out of wall time, another run's messages reached this one, or the
# scenario's recording could not be written
FLIGHT_SOFTWARE_ERROR = "flight_software"
NO_ANSWER = "no_answer"
NODE_DIED = "node_died"
TIMEOUT = "timeout"
INTERFERENCE = "interference"
RECORDING = "recording"
ERROR_KINDS = (FLIGHT_SOFTWARE_ERROR, NO_ANSWER, NODE_DIED, TIMEOUT, INTERFERENCE, RECORDING)


def run_error(kind: str, text: str, **details) -> dict:
    """One error of a run, as every part of the graph reports it: ``kind`` (ERROR_KINDS), a
    one-line ``text``, and the details (node, t, type, where, traceback, ...)."""
    if kind not in ERROR_KINDS:
        raise ValueError(f"unknown run error kind {kind!r}")
    return {"kind": kind, "text": text, **details}


# The line each process of a suite's runner writes to its log when a scenario begins (the mark,
# then the scenario's id): mars-deploy fsil splits the job's logs at these lines into each
# scenario's own logs (marsdeploy_ros.fsil_executors.split_logs).
SCENARIO_LOG_MARK = "=== scenario: "
