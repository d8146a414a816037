"""What became of a scenario of a suite (``mars-deploy fsil``), one definition for the runner,
its JUnit report and its Markdown and HTML report."""

MET, NOT_MET, ERROR, NOT_RUN = "met", "not met", "error", "not run"
# a testcase's offline rerun line when the flight software ran in its own process
NO_OFFLINE = "none (the flight software runs in its own process: --sequencer-cmd)"
