# Two entry points for a fresh machine with Python 3.11:
#   make demo   - set up .venv and run the closed-loop demo and the MR-versus-passive report
#   make test   - set up .venv and run the whole test suite (vcan tests inside a vcan-capable kernel)
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: demo test test-fast lint bench clean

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

clean:
	rm -rf $(VENV) report build *.egg-info

# The gateway install: wheels for an offline install on WHEEL_ARCH (the gateway's `uname -m`:
# aarch64, armv7l or x86_64) in wheelhouse/WHEEL_ARCH/; the offline install, the gateway check and
# the base package's tests in an emulated arm64 (test-armhf: armhf) Debian userland. docs/deploy.md.
.PHONY: wheelhouse test-arm64 test-armhf
WHEEL_ARCH ?= aarch64

wheelhouse: $(STAMP)
	$(BIN)/python scripts/wheelhouse $(WHEEL_ARCH)

test-arm64: $(STAMP)
	PYTHON=$(BIN)/python scripts/test-arm64

test-armhf: $(STAMP)
	MR_ARM_ARCH=armhf PYTHON=$(BIN)/python scripts/test-arm64
