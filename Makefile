# The two commands a newcomer runs: `make demo` and `make test`.
SHELL := /bin/bash
.SHELLFLAGS := -eo pipefail -c
PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
# This machine's pip configuration names index folders that may not exist; drop that noise.
pip_install = $(PY) -m pip install --quiet $(1) 2>&1 | { grep -v "^WARNING: Location 'file:" || true; }
# pytest-xdist workers of make test (the suite waits on processes and DDS as much as it computes).
TEST_WORKERS ?= 2
RUN_DIR ?= runs/$(shell date +%Y%m%d-%H%M%S)

export AMENT_PREFIX_PATH := $(abspath $(VENV))
export ROS_AUTOMATIC_DISCOVERY_RANGE := LOCALHOST

.PHONY: venv demo test bench clean

venv: $(STAMP)

$(STAMP): requirements.txt setup.py
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(call pip_install,--upgrade pip setuptools wheel)
	$(call pip_install,-r requirements.txt)
	$(call pip_install,--no-deps --no-build-isolation -e .)
	$(PY) -m hsv_ros.jit
	touch $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/hsv sil --scenario paper --out $(RUN_DIR)

test: $(STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/lint-imports --no-cache
	$(VENV)/bin/mypy
	$(PY) -m pytest -n $(TEST_WORKERS) --dist worksteal

bench: $(STAMP)
	$(PY) bench/run.py

clean:
	rm -rf build install log runs .pytest_cache
