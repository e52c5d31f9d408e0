# The whole set-up on a fresh machine with Python 3.11 and make: `make plan`, `make test`, `make lint`.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
LINT   := $(VENV)/.installed-lint

.PHONY: plan test lint install bench bench-speed clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

$(STAMP): $(BIN)/python pyproject.toml
	$(BIN)/python -m pip install --quiet -e ".[test]"
	touch $(STAMP)

install: $(STAMP)

# ruff and mypy (the lint extra) in the same .venv as the tests: mypy reads the installed
# packages' types, so it sees what the tests run with
$(LINT): $(STAMP)
	$(BIN)/python -m pip install --quiet -e ".[lint]"
	touch $(LINT)

lint: $(LINT)
	$(BIN)/ruff check smsrs_plan tests benchmarks
	$(BIN)/ruff format --check smsrs_plan tests benchmarks
	$(BIN)/mypy

plan: $(STAMP)
	$(BIN)/smsrs-plan plan --from current --to case1

# every core, one test file per worker (a file's fixtures are made once)
test: $(STAMP)
	$(BIN)/python -m pytest -q -n auto --dist loadfile

bench: $(STAMP)
	$(BIN)/python benchmarks/ik_cases.py

bench-speed: $(STAMP)
	$(BIN)/python benchmarks/throughput.py
	$(BIN)/python benchmarks/paper_cases_fast.py
	$(BIN)/python benchmarks/random_targets.py --json out/random_targets.json

clean:
	rm -rf $(VENV) out .pytest_cache
