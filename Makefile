# The two commands of the README: `make demo` (the main job) and `make test` (the test suite).
# Both run scripts/setup.sh first, which installs what is missing and is quick when nothing is.
.PHONY: setup demo test test-all lint format

VENV := .venv/bin

setup:
	@scripts/setup.sh

# The main job: the whole benchmark at reduced size (runs/demo/report.md, results.json).
demo: setup
	$(VENV)/meshtwin selfcheck --no-trace
	$(VENV)/meshtwin demo --out runs/demo

test: setup
	$(VENV)/python -m pytest

# Also the slow tests (excluded from `make test`).
test-all: setup
	$(VENV)/python -m pytest -m "slow or not slow"

lint: setup
	$(VENV)/ruff check .
	$(VENV)/ruff format --check .

format: setup
	$(VENV)/ruff check --fix .
	$(VENV)/ruff format .
