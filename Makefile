# Two commands set up a fresh machine: `make run` and `make test`. Both create .venv on first use.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed-stamp

.PHONY: run test build lint clean fuzz bench

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[dev]'
	touch $(STAMP)

build: $(STAMP)
	$(PY) -m fmus.build --dest build/fmus --ssp models.ssp

run: build
	$(PY) -m orchestrator run models.ssp --scenario uncertain_plus --output results/run.csv --plot

test: $(STAMP)
	$(PY) -m pytest -q -p no:cacheprovider tests

lint: $(STAMP)
	$(PY) -m ruff check fmus orchestrator tests benchmarks

clean:
	rm -rf build results .pytest_cache
