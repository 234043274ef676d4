# dacsac: one command to set up and train, one to test.
#   make train   set up (first time only), then train DAC-SAC over the ROS 2 nodes
#   make test    set up (first time only), then lint and run every test
# `make setup` is idempotent: it only redoes a step whose inputs changed.

SHELL := /bin/bash
PYTHON ?= python3.11
VENV := .venv
PY := $(VENV)/bin/python
DEPS_STAMP := $(VENV)/.dacsac-deps
BUILD_STAMP := ros_ws/install/.dacsac-build
PKGS := dacsac_ros uav_sim dacsac_policy dacsac_trainer dacsac_drone
# Every ROS process started from here keeps DDS discovery on this host (see docs/ros.md, scale-out).
export ROS_AUTOMATIC_DISCOVERY_RANGE ?= LOCALHOST
WITH_ENV := source ./env.sh &&

WS_INPUTS := $(wildcard ros_ws/src/*/package.xml ros_ws/src/*/setup.py ros_ws/src/*/setup.cfg \
	ros_ws/src/*/CMakeLists.txt ros_ws/src/*/msg/*.msg ros_ws/src/*/srv/*.srv \
	ros_ws/src/*/launch/*.py ros_ws/src/*/config/*.yaml ros_ws/src/*/config/*.xml)

.PHONY: setup train test lint bench eval clean distclean constraints

setup: $(BUILD_STAMP)
	@echo "setup: ready (source env.sh to use the workspace in your shell)"

$(DEPS_STAMP): requirements/base.txt requirements/ros-build.txt requirements/constraints.txt \
		scripts/install_deps.py
	@command -v $(PYTHON) >/dev/null || { echo "setup: $(PYTHON) not found; install Python 3.11" >&2; exit 1; }
	@command -v cmake >/dev/null || { echo "setup: cmake not found; install CMake >= 3.8 (dacsac_interfaces)" >&2; exit 1; }
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet -c requirements/constraints.txt uv
	$(PY) scripts/install_deps.py --quiet -r requirements/base.txt -r requirements/ros-build.txt -c requirements/constraints.txt
	$(PY) scripts/fix_ros_cmake_paths.py $(VENV)
	$(PY) scripts/install_deps.py --quiet --no-deps --no-build-isolation $(foreach p,$(PKGS),-e ros_ws/src/$(p))
	touch $@

# scripts/build_workspace.sh is the one workspace build, shared with docker/Dockerfile.
$(BUILD_STAMP): $(DEPS_STAMP) $(WS_INPUTS) scripts/build_workspace.sh
	$(WITH_ENV) scripts/build_workspace.sh
	touch $@

train: setup
	$(WITH_ENV) dacsac ros-train --config ros_ws/src/dacsac_trainer/config/make_train.yaml $(TRAIN_ARGS)

eval: setup
	$(WITH_ENV) dacsac eval $${CHECKPOINT:-runs/make-train/best.pt} --suite paper --out runs/eval $(EVAL_ARGS)

bench: setup
	$(WITH_ENV) dacsac bench sim --json runs/bench/sim.json
	$(WITH_ENV) dacsac bench learner --json runs/bench/learner.json
	$(WITH_ENV) dacsac bench ros --json runs/bench/ros.json

lint: setup
	$(VENV)/bin/ruff check .
	$(VENV)/bin/hadolint --failure-threshold warning docker/Dockerfile
	bash -n docker/*.sh scripts/*.sh
	if command -v shellcheck >/dev/null; then shellcheck docker/*.sh scripts/*.sh; fi

# pytest-xdist: a test file per worker at a time (module fixtures start once), the longest files first
# (tests/conftest.py, LONGEST_FIRST: --no-loadscope-reorder keeps that order); tests/domains.py gives
# each worker its own ROS domains. Three workers on two cores: the ROS tests wait on process start-up
# and DDS discovery, which a third worker fills; a fourth was slower (592 s against 360-422 s for three
# in the same hour, a loaded machine: docs/results/test_suite_speed.json, docs/benchmarks.md).
# TEST_WORKERS=0 runs the suite in one process.
TEST_WORKERS ?= 3
test: lint
	$(WITH_ENV) python -m pytest -n $(TEST_WORKERS) --dist loadfile --no-loadscope-reorder $(PYTEST_ARGS)

constraints:
	(echo "# Exact versions of every dependency, from 'pip freeze' of a working .venv (Python 3.11, CPU)."; \
	 echo "# Regenerate with: make constraints"; \
	 $(PY) -m pip freeze --exclude-editable | sed 's/^torch==\(.*\)+cpu$$/torch==\1/') > requirements/constraints.txt

clean:
	rm -rf ros_ws/build ros_ws/install ros_ws/log

distclean: clean
	rm -rf $(VENV)
