# The README's two commands: `make demo` and `make test`. Both start with an idempotent `make setup`.
# `make unit`: the unit level without its slow tests (docs/testing.md), fast and without DDS (SUBGOAL_NO_DDS=1 fails
# any test that initialises rclpy).
SHELL := /bin/bash
.DEFAULT_GOAL := demo
ROOT := $(abspath .)
VENV := $(ROOT)/.venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.requirements.stamp
# the interpreter the venv is made from; Python 3.11 exactly (requirements.in says why)
PYTHON ?= python3
PYTHON_REQUIRED := 3.11
SCENARIO ?= field3
# the simulator at most RTF x real time (0: as fast as the machine allows). 4 is faster in wall time
# and shorter in travel on this machine than unthrottled (bench_graph, README "The experiment run")
RTF ?= 4
# DDS never leaves loopback: every process started from here inherits this.
export ROS_AUTOMATIC_DISCOVERY_RANGE := LOCALHOST
export PATH := $(VENV)/bin:$(PATH)

.PHONY: setup python-version venv build demo test unit experiment image test-image clean

setup: python-version venv build

# the venv's interpreter if there is one, else $(PYTHON): one line and exit 2 if it is not 3.11
python-version:
	@py=$(PY); test -x $$py || py=$$(command -v $(PYTHON)) || { echo "make setup: $(PYTHON) not found; Python $(PYTHON_REQUIRED) is required (make setup PYTHON=/path/to/python$(PYTHON_REQUIRED))" >&2; exit 2; }; \
	v=$$($$py -c 'import sys; print("Python %d.%d" % sys.version_info[:2])' 2>/dev/null) || v="not runnable"; \
	test "$$v" = "Python $(PYTHON_REQUIRED)" || { echo "make setup: Python $(PYTHON_REQUIRED) is required (pybullet 3.2.7 has wheels up to 3.11, numpy/scipy need >= 3.11), but $$py is $$v; run make setup PYTHON=/path/to/python$(PYTHON_REQUIRED)$$(test $$py = $(PY) && echo ' after rm -rf .venv')" >&2; exit 2; }

venv: $(STAMP)

# requirements.txt is compiled from requirements.in with hashes (docs/dependencies.md); every
# file pip installs must match one of them
$(STAMP): requirements.txt | python-version
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --disable-pip-version-check -q --require-hashes -r requirements.txt 2>&1 | { grep -v "^WARNING: Location" || true; }
	@touch $(STAMP)

# the interface packages (ament_cmake + rosidl) find the wheels' CMake configs and typesupports
# through the venv prefix; a ROS install's AMENT_PREFIX_PATH, when sourced, is kept
ROS_BUILD_ENV = VIRTUAL_ENV=$(VENV) AMENT_PREFIX_PATH="$(VENV)$${AMENT_PREFIX_PATH:+:$$AMENT_PREFIX_PATH}" \
	CMAKE_PREFIX_PATH="$(VENV)$${CMAKE_PREFIX_PATH:+:$$CMAKE_PREFIX_PATH}"
# ros_ws/fallback/tf2_msgs only where tf2_msgs does not import without this workspace (the PyPI
# wheels have none; a ROS install does): ros_ws/fallback/README.md
TF2_FALLBACK = $(shell cd / && env -u AMENT_PREFIX_PATH PYTHONPATH="$$(printf %s "$$PYTHONPATH" | tr : '\n' | grep -v '^$(ROOT)/ros_ws/install' | paste -sd:)" $(PY) -c 'import tf2_msgs' >/dev/null 2>&1 || echo "--paths fallback/tf2_msgs")

build: $(STAMP)
	cd ros_ws && $(ROS_BUILD_ENV) flock .build.lock colcon --log-base log build --symlink-install --base-paths src $(TF2_FALLBACK) --event-handlers console_cohesion- summary+ >/dev/null
	$(PY) tools/venv_wrappers.py --workspace ros_ws --venv $(VENV)

# the whole node graph on $(SCENARIO); subgoal-demo claims its own ROS domain, output in runs/<UTC timestamp>/
demo: setup
	$(VENV)/bin/subgoal-demo --scenario $(SCENARIO) --real-time-factor $(RTF)

# the paper's Table II on paper3 (no ROS): 100 trials with and without intermediate goals
experiment: setup
	$(PY) tools/with_domain.py -- $(VENV)/bin/subgoal-experiment --scenario paper3 --trials 100 --seed 1 --json runs/experiment_paper3.json --plot runs/series_paper3.png

test: setup
	$(PY) tools/with_domain.py -- $(PY) -m pytest

unit: setup
	SUBGOAL_NO_DDS=1 $(PY) -m pytest -m "unit and not slow" -q

# the product's OCI image `subgoal` (docker build where a daemon answers, else buildah on a debootstrap
# base; docker/image.sh, docs/ros.md); no venv needed
image:
	docker/image.sh

# builds the image, runs subgoal-demo on field3 in it and checks SUCCESS in its summary (not in `make
# test`: a cold build takes ~10 min; docs/testing.md)
test-image: image
	docker/test_image.sh

clean:
	rm -rf ros_ws/build ros_ws/install ros_ws/log
