# CloudNav — the two commands: `make up` runs the whole system, `make test` passes the tests.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed-$(shell cat pyproject.toml setup.py | cksum | cut -d' ' -f1)
# pytest processes (pytest-xdist, one test file per process at a time). Most of the suite's time is real
# systems running in real time (robots driving, drones flying): `make test TEST_WORKERS=2` overlaps two and
# takes ~22 min instead of ~36, but on 2 cores two real systems at once still miss a time-out now and then
# (2 of 1874 in the last clean-clone run), so one process is the default.
TEST_WORKERS ?= 1

.PHONY: up test install lint browser clean bench

$(BIN)/python:
	$(PY) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip setuptools wheel

$(STAMP): $(BIN)/python pyproject.toml setup.py
	$(BIN)/pip install -q -e '.[dev]'
	rm -f $(VENV)/.installed-*
	touch $(STAMP)

install: $(STAMP)

# Debian's chromium for the browser tests (never `playwright install`).
browser:
	@command -v chromium >/dev/null 2>&1 || { \
	  echo "installing Debian chromium for the browser tests"; \
	  (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium) >/dev/null; }

up: install
	$(BIN)/cloudnav up

lint: install
	$(BIN)/ruff check .
	$(BIN)/lint-imports
	$(BIN)/mypy protocol app/riskmap app/navigation agents/ground_robot/control app/coordinator/machine.py app/coordinator/priorities.py app/coordinator/courier/machine.py app/coordinator/virgil/session.py app/coordinator/virgil/catalogue.py app/coordinator/virgil/obstacles.py

test: install browser
	$(BIN)/ruff check .
	$(BIN)/lint-imports
	$(BIN)/mypy protocol app/riskmap app/navigation agents/ground_robot/control app/coordinator/machine.py app/coordinator/priorities.py app/coordinator/courier/machine.py app/coordinator/virgil/session.py app/coordinator/virgil/catalogue.py app/coordinator/virgil/obstacles.py
	$(BIN)/python -m pytest -n $(TEST_WORKERS) --dist loadfile

bench: install
	$(BIN)/python bench/fleet_load.py

clean:
	rm -rf $(VENV) .cloudnav .pytest_cache .mypy_cache .ruff_cache
