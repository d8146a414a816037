# marsdeploy: two commands.
#   make demo  - set up .venv and run the main job (nominal deployment at the paper's design point)
#   make test  - set up .venv and run lint, format check, the whole test suite (no test may skip)
#                and the mutation check (planted mistakes in sim_core must each fail a test)
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test pytest mutation lint bench results clean browser

$(BIN)/python:
	$(PY) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip

ROS_PKG := ros2_ws/src/marsdeploy_ros

# Reinstall only when the package metadata changes (the installs are editable).
$(STAMP): pyproject.toml $(ROS_PKG)/setup.py | $(BIN)/python
	$(BIN)/python -m pip install -q -e '.[dev,ros]'
	$(BIN)/python -m pip install -q -e $(ROS_PKG)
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
	$(BIN)/python -m marsdeploy_tools.msgbuild
	touch $(MSGS)

# The main job: the paper's design point through the ROS 2 graph, recorded to MCAP.
demo: $(MSGS)
	mkdir -p runs/demo
	$(BIN)/mars-deploy graph --F 0.7 --t-sr 1.0 --record runs/demo/deployment.mcap --logs runs/demo/logs

lint: $(MSGS)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

test: pytest mutation

# The web viewer's pictures are checked in a real browser: Chromium from the system's packages
# (Playwright drives it; its own browser download is not needed). Installed when missing and
# apt-get is usable; otherwise the browser test says loudly that it could not run.
browser:
	@command -v chromium >/dev/null || command -v chromium-browser >/dev/null || \
	  { command -v apt-get >/dev/null && [ "$$(id -u)" = 0 ] && \
	    { apt-get install -y -qq chromium >/dev/null || \
	      { apt-get update -qq && apt-get install -y -qq chromium >/dev/null; }; }; } || \
	  echo "warning: chromium could not be installed; the browser test will fail or skip"

# MARSDEPLOY_REQUIRE_ALL=1: the independent checks (MuJoCo, Pinocchio, OpenTURNS, the MCAP readers,
# the ROS graph, the browser) must run; a skip fails the session (tests/conftest.py).
pytest: lint browser
	MARSDEPLOY_REQUIRE_ALL=1 $(BIN)/python -m pytest -q -rs

mutation: $(MSGS)
	$(BIN)/python tools/mutation_check.py --jobs 2

bench: $(STAMP)
	$(BIN)/python benchmarks/bench_simulate.py
	$(BIN)/python benchmarks/bench_grid.py
	$(BIN)/python benchmarks/bench_graph.py
	$(BIN)/python benchmarks/bench_fsil.py
	$(BIN)/python benchmarks/bench_view.py
	$(BIN)/python benchmarks/bench_compare.py
	$(BIN)/python tools/docs_results.py --write

# the model's quoted results, the mechanism audit, the assumption-sensitivity grids and the Monte
# Carlo check (about ten minutes), then the docs' tables. The calibration search itself
# (tools/calibrate.py, about fifteen minutes) is run on purpose, not by this target.
results: $(STAMP)
	$(BIN)/python tools/model_results.py
	$(BIN)/python tools/mechanism_audit.py
	$(BIN)/python tools/assumption_sensitivity.py
	$(BIN)/python tools/montecarlo_check.py
	$(BIN)/python tools/readme_figures.py
	$(MAKE) browser
	$(BIN)/python tools/viewer_figures.py
	$(BIN)/python tools/docs_results.py --write

clean:
	rm -rf $(VENV) runs .pytest_cache
