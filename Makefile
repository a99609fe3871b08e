# Two commands do all the set-up: `make demo` and `make test`. Both create .venv first.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: venv demo test test-install docs clean

venv: $(STAMP)

# Re-install only when the project's dependencies change, so repeated runs are quick. Every extra, at the
# exact versions of requirements.lock (pyproject.toml gives the compatible ranges). --no-compile: Python
# compiles a module when it is first imported instead; byte-compiling all 3 GB up front took the install from
# 2:55 to 5:05 on a 2-core machine, and the modules egotrav imports then compiled in about 10 s.
$(STAMP): pyproject.toml requirements.lock
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --no-compile -c requirements.lock -e '.[all,dev]'
	touch $(STAMP)

demo: venv
	$(BIN)/egotrav demo --out out/demo

# Lint, format and type checks first (seconds), then the tests (minutes).
test: venv
	$(BIN)/ruff check src
	$(BIN)/ruff format --check src
	$(BIN)/mypy
	$(BIN)/python -m pytest -q -n 2 --dist loadfile --no-loadscope-reorder

# The robot's install from the package index in a new environment (left out of `make test`: 6-13 minutes).
test-install: venv
	$(BIN)/python -m pytest -q -m index tests/test_packaging.py

# docs/stages/ from the config models (a test fails when they are stale).
docs: venv
	$(BIN)/python -m egotrav.reference docs/stages

clean:
	rm -rf $(VENV) out
