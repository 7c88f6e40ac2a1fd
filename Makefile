# The README's two commands. Both create .venv when it is missing and install the pinned stack
# (requirements.lock) into it first, so they work on a fresh machine.
SHELL := /bin/bash
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
PIP_VERSION := 26.3

# Every ROS process started from here keeps DDS discovery on this host (docs/stack.md).
export ROS_AUTOMATIC_DISCOVERY_RANGE := LOCALHOST
export AMENT_PREFIX_PATH := $(abspath $(VENV))
# The tests start some sixty Python processes: with bytecode caches written, each later run imports
# the package and the tests compiled, not from source; 313 against 356 CPU-s (docs/testing.md).
unexport PYTHONDONTWRITEBYTECODE

.PHONY: test test-quick lint demo lock clean

# The tests on JOBS pytest-xdist workers, each in a DDS domain of its own (test/conftest.py): most
# tests wait on node processes, DDS and bags played in real time, so three workers keep two cores
# busier than two do (docs/testing.md). `make test JOBS=1` runs them in this one process.
JOBS ?= 3
PYTEST_JOBS := $(if $(filter-out 0 1,$(JOBS)),-n $(JOBS) --dist worksteal)

test: lint
	$(PY) -m pytest $(PYTEST_JOBS)

# Every test but the slowest (marked `slow` in test/conftest.py): the quick loop while editing.
test-quick: lint
	$(PY) -m pytest -m "not slow" $(PYTEST_JOBS)

# pycodestyle and pyflakes through ruff (ruff.toml), as flake8 would; no reformatting.
lint: $(STAMP)
	$(VENV)/bin/ruff check .

demo: $(STAMP)
	$(VENV)/bin/pa-bicoop demo

$(STAMP): requirements.lock setup.py
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --disable-pip-version-check pip==$(PIP_VERSION)
	$(PY) -m pip install --quiet -r requirements.lock
	$(PY) -m pip install --quiet --no-deps --no-build-isolation -e .
	@touch $@

# Resolve requirements.in in a scratch venv and rewrite requirements.lock from it. The existing
# pins are constraints, so only new requirements (and their new dependencies) are added and no
# pinned version moves; `make lock LOCK_UPGRADE=1` re-resolves everything on purpose (docs/stack.md).
LOCK_CONSTRAINTS := $(if $(LOCK_UPGRADE),,$(if $(wildcard requirements.lock),-c requirements.lock))
lock:
	rm -rf .lock-venv && $(PYTHON) -m venv .lock-venv
	.lock-venv/bin/pip install --quiet pip==$(PIP_VERSION)
	.lock-venv/bin/pip install --quiet -r requirements.in $(LOCK_CONSTRAINTS)
	.lock-venv/bin/python tools/write_lock.py requirements.lock
	rm -rf .lock-venv

clean:
	rm -rf $(VENV) .pytest_cache *.egg-info
