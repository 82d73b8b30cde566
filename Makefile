# kickopt: two commands from a fresh clone — `make solve` and `make test`.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: solve test lint sysdeps firmware bench clean

$(STAMP): pyproject.toml
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test]'
	@touch $(STAMP)

# The first command a user runs: the free kick most likely to score in the far top corner.
solve: $(STAMP)
	$(VENV)/bin/kickopt solve --scenario free-kick --target top-corner

# Debian packages the firmware tests need (gcc-avr, avr-libc, simavr, ...); no-op when present.
sysdeps:
	bash .ci/install-sysdeps.sh

# Wristband firmware (9600 baud; 115200 and the AVR self-test image for the tests) and its simavr harness.
firmware: sysdeps
	$(MAKE) -C device/firmware
	$(MAKE) -C device/firmware BAUD=115200 BUILD=build/115200
	$(MAKE) -C device/firmware selftest
	$(MAKE) -C device/sim

lint: $(STAMP)
	$(VENV)/bin/ruff check .

# One pytest worker per core (at most 4), each test file on one worker: most of the suite's
# time is XLA compiling, one core per program, and a file's module-scoped programs compile once.
TEST_WORKERS ?= $(shell n=$$(nproc 2>/dev/null || echo 2); [ $$n -gt 4 ] && n=4; echo $$n)

test: $(STAMP) sysdeps firmware lint
	$(VENV)/bin/python -m pytest -q -n $(TEST_WORKERS) --dist loadfile

bench: $(STAMP)
	$(PY) benchmarks/bench_integrators.py

clean:
	rm -rf $(VENV) build device/firmware/build device/sim/build
