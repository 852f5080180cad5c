# Two commands on a fresh machine: `make run` and `make test`.
# Both create the virtual environment (.venv) when it is missing.

PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed-stamp

.PHONY: run test test-fast test-all lint format bench clean-venv

$(STAMP): pyproject.toml constraints.txt
	@$(PYTHON) -c 'import sys; sys.exit(0 if sys.version_info >= (3, 11) else "uasnet needs Python >= 3.11; set PYTHON=python3.11 (or newer)")'
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --disable-pip-version-check -c constraints.txt -e '.[dev,learn,experiments]'
	$(BIN)/python -m pip install --quiet --disable-pip-version-check -c constraints.txt --no-deps MAVProxy
	touch $(STAMP)

run: $(STAMP)
	$(BIN)/uasnet mission run scenarios/demo.yaml --policy policies/trained/madrl_sa_demo.onnx --speedup 10 --out results/demo

# two worker processes (pytest-xdist), whole test files per worker: module fixtures run once
# and each worker draws its UDP ports from its own window (tests/harness/ports.py)
XDIST := -n 2 --dist loadfile

test: $(STAMP)
	$(BIN)/python -m pytest $(XDIST)

# the inner loop: no slow, real-time or external-client tests (deterministic)
test-fast: $(STAMP)
	$(BIN)/python -m pytest $(XDIST) -m 'not slow and not realtime and not conformance'

test-all: $(STAMP)
	$(BIN)/python -m pytest -m ''

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/mypy

format: $(STAMP)
	$(BIN)/ruff format .
	$(BIN)/ruff check --fix .

bench: $(STAMP)
	$(BIN)/python benchmarks/world_step.py

clean-venv:
	rm -rf $(VENV)
