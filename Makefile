# Two commands: `make demo` and `make test`. Both set up .venv/ (and the apt packages and the
# project's own ROS 2 message package) idempotently, then run.
SHELL := /bin/bash
VENV := .venv
PY := $(VENV)/bin/python
BIN := $(VENV)/bin
# DDS stays on loopback, always; a per-run domain so two runs never cross-talk.
export ROS_AUTOMATIC_DISCOVERY_RANGE := LOCALHOST
export ROS_DOMAIN_ID ?= $(shell python3 -c 'import random; print(random.randint(1, 101))')
# Where the project's message package is installed (see scripts/build_msgs.sh).
MSGS_PREFIX := $(abspath $(VENV))/rulelang_msgs
export AMENT_PREFIX_PATH := $(MSGS_PREFIX):$(abspath $(VENV))
export LD_LIBRARY_PATH := $(MSGS_PREFIX)/lib:$(LD_LIBRARY_PATH)
export PYTHONPATH := $(MSGS_PREFIX)/lib/python3.11/site-packages:$(PYTHONPATH)

MSG_SOURCES := $(wildcard interfaces/rulelang_msgs/msg/*.msg) interfaces/rulelang_msgs/CMakeLists.txt interfaces/rulelang_msgs/package.xml

.PHONY: setup demo test check-generated lint clean

setup: $(VENV)/.deps-stamp $(VENV)/.apt-stamp $(VENV)/.msgs-stamp

$(VENV)/.deps-stamp: pyproject.toml
	test -x $(PY) || python3 -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e '.[ros,rosbuild,sim,dev]'
	$(PY) -m pip check
	touch $@

# Debian packages: Chromium for the browser test (never `playwright install`), fonts for it.
$(VENV)/.apt-stamp:
	bash scripts/install_apt.sh
	touch $@

$(VENV)/.msgs-stamp: $(VENV)/.deps-stamp $(MSG_SOURCES) scripts/build_msgs.sh dispatcher/ros/env.py
	bash scripts/build_msgs.sh $(VENV) $(MSGS_PREFIX)
	touch $@

check-generated: setup
	$(BIN)/rulelang compile rules --check generated_nets
	$(BIN)/rulelang check rules
	$(BIN)/rulelang check generated_nets

demo: setup
	bash scripts/demo.sh

# RULELANG_NO_SKIPS: everything is set up here, so a skipped test fails (tests/conftest.py).
test: setup check-generated
	RULELANG_NO_SKIPS=1 $(BIN)/python -m pytest -q -p no:cacheprovider -rs

lint: setup
	$(BIN)/mypy
	$(BIN)/ruff check rulecore rulelang dispatcher tests

clean:
	rm -rf $(VENV) build
