# marsdeploy: two commands.
#   make demo  - set up .venv and run the main job (nominal deployment at the paper's design point)
#   make test  - set up .venv and run lint, format check, the whole test suite (no test may skip)
#                and the mutation check (planted mistakes in sim_core must each fail a test)
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test pytest mutation lint bench results clean browser

# `make test` times each stage (tools/stage.sh) and prints the table at its end; the log starts
# afresh with each `make test`.
STAGE_LOG := $(CURDIR)/.stage_times
export STAGE_LOG
STAGE := bash tools/stage.sh
ifneq ($(filter test,$(MAKECMDGOALS)),)
$(shell rm -f $(STAGE_LOG))
endif

# The installer is uv (from PyPI, into the venv): it resolves the same versions as pip and, from
# empty caches here, installs everything in 27 s against pip's 68 s. It compiles the bytecode as
# pip does (--compile-bytecode): where PYTHONDONTWRITEBYTECODE is set nothing compiles it later.
$(BIN)/python:
	$(STAGE) venv $(PY) -m venv $(VENV)

$(BIN)/uv: | $(BIN)/python
	$(STAGE) venv $(BIN)/python -m pip install -q uv

ROS_PKG := ros2_ws/src/marsdeploy_ros
# the client for flight software in its own process (plain rclpy, nothing of marsdeploy)
FSW_PKG := ros2_ws/src/marsdeploy_fsw

# Reinstall only when the package metadata changes (the installs are editable).
$(STAMP): pyproject.toml $(ROS_PKG)/setup.py $(FSW_PKG)/setup.py | $(BIN)/uv
	mkdir -p $(VENV)/.tmp  # uv's build locks go here, not into the machine's /tmp
	$(STAGE) install env TMPDIR=$(CURDIR)/$(VENV)/.tmp $(BIN)/uv pip install -q \
	  --python $(BIN)/python --compile-bytecode -e '.[dev,ros]' -e $(ROS_PKG) -e $(FSW_PKG)
	rm -rf $(VENV)/.tmp
	touch $(STAMP)

# tf2_msgs (the recordings' /tf and /tf_static) is not among the PyPI message wheels: generated
# from its definition with the wheels' rosidl generators, compiled (cc, c++) and installed into
# the venv, so `mcap replay` publishes the transforms (marsdeploy_tools.msgbuild; nothing is
# built where Python already imports tf2_msgs, e.g. a sourced ROS 2 install).
MSGS := $(VENV)/.msgs-built
$(MSGS): $(STAMP) tools/marsdeploy_tools/msgbuild.py sim_core/interface/ros2msg.py
	@command -v c++ >/dev/null || { command -v apt-get >/dev/null && [ "$$(id -u)" = 0 ] && \
	  { apt-get install -y -qq g++ >/dev/null || \
	    { apt-get update -qq && apt-get install -y -qq g++ >/dev/null; }; }; } || \
	  echo "warning: no C++ compiler could be installed; msgbuild will say what it lacks"
	$(STAGE) msgbuild $(BIN)/python -m marsdeploy_tools.msgbuild
	touch $(MSGS)

# The main job: the paper's design point through the ROS 2 graph, recorded to MCAP.
demo: $(MSGS)
	mkdir -p runs/demo
	$(BIN)/mars-deploy graph --F 0.7 --t-sr 1.0 --record runs/demo/deployment.mcap --logs runs/demo/logs

lint: $(MSGS)
	$(STAGE) lint $(BIN)/ruff check .
	$(STAGE) lint $(BIN)/ruff format --check .

test: pytest mutation
	@$(STAGE) --report

# The web viewer's pictures are checked in a real browser: Chromium from the system's packages
# (Playwright drives it; its own browser download is not needed). Installed when missing and
# apt-get is usable; otherwise the browser test says loudly that it could not run.
browser:
	@$(STAGE) browser sh -c 'command -v chromium >/dev/null || command -v chromium-browser >/dev/null || \
	  { command -v apt-get >/dev/null && [ "$$(id -u)" = 0 ] && \
	    { apt-get install -y -qq chromium >/dev/null || \
	      { apt-get update -qq && apt-get install -y -qq chromium >/dev/null; }; }; } || \
	  echo "warning: chromium could not be installed; the browser test will fail or skip"'

# MARSDEPLOY_REQUIRE_ALL=1: the independent checks (MuJoCo, Pinocchio, OpenTURNS, the MCAP readers,
# the ROS graph, the browser) must run; a skip fails the session (tests/conftest.py).
# TEST_JOBS processes at once (pytest-xdist), each test file whole on one of them (a file's
# module fixtures computed once; tests/conftest.py keeps their domains and scratch apart).
TEST_JOBS ?= 2
# The sources are compiled to bytecode first: where PYTHONDONTWRITEBYTECODE is set (as in some CI
# images) every process of the graph would otherwise compile sim_core again (about 0.3 s each).
pytest: lint browser
	$(STAGE) pytest $(BIN)/python -m compileall -q sim_core tools ros2_ws/src tests
	MARSDEPLOY_REQUIRE_ALL=1 $(STAGE) pytest $(BIN)/python -m pytest -q -rs \
	  -n $(TEST_JOBS) --dist loadfile --durations 15

mutation: $(MSGS)
	$(STAGE) mutation $(BIN)/python tools/mutation_check.py --jobs 2

bench: $(STAMP)
	$(BIN)/python benchmarks/bench_simulate.py
	$(BIN)/python benchmarks/bench_kernel.py
	$(BIN)/python benchmarks/bench_grid.py
	$(BIN)/python benchmarks/bench_graph.py
	$(BIN)/python benchmarks/bench_fsil.py
	$(BIN)/python benchmarks/bench_fsil_cluster.py
	$(BIN)/python benchmarks/bench_view.py
	$(BIN)/python benchmarks/bench_compare.py
	$(BIN)/python tools/docs_results.py --write

# the model's quoted results, the mechanism audit, the assumption-sensitivity grids, the step
# study and the Monte Carlo check (about fifteen minutes), then the docs' tables. The calibration
# search itself (tools/calibrate.py, about fifteen minutes) is run on purpose, not by this target.
results: $(STAMP)
	$(BIN)/python tools/model_results.py
	$(BIN)/python tools/mechanism_audit.py
	$(BIN)/python tools/assumption_sensitivity.py
	$(BIN)/python tools/step_study.py
	$(BIN)/python tools/montecarlo_check.py
	$(BIN)/python tools/readme_figures.py
	$(MAKE) browser
	$(BIN)/python tools/viewer_figures.py
	$(BIN)/python tools/docs_results.py --write

clean:
	rm -rf $(VENV) runs .pytest_cache
