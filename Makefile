# Two entry points for a fresh machine with Python 3.11:
#   make demo   - set up .venv and run the closed-loop demo and the MR-versus-passive report
#   make test   - set up .venv and run the whole test suite (vcan tests inside a vcan-capable kernel)
#   make mutation - mutation testing of the ECU's decision logic (kill rate, at least 95 %)
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: demo test test-fast lint bench mutation clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e '.[sim,dev]'
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/mr-sim report --out report

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

# Lint, then the host tests (all but the SocketCAN tests), then the vcan-marked tests on a real vcan0.
test: $(STAMP) lint
	$(BIN)/python -m pytest -q -m "not vcan"
	scripts/with-vcan $(BIN)/python -m pytest -q -m vcan

test-fast: $(STAMP)
	$(BIN)/python -m pytest -q -m "not vcan"

bench: $(STAMP)
	$(BIN)/python benchmarks/run_all.py

# Mutation testing of the ECU's decision modules (list: [tool.mutmut] in pyproject.toml): prints the
# kill rate per module and its wall time; fails under 95 % or on a survivor not in
# tests/mutation/equivalent.txt.
mutation: $(STAMP)
	$(BIN)/python scripts/mutation.py

clean:
	rm -rf $(VENV) report build mutants *.egg-info
