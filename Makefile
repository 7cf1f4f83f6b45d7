# Two commands set up a fresh machine: `make run` and `make test`. Both create .venv on first use.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed-stamp

.PHONY: run test build lint clean fuzz bench docs figure

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[dev]'
	touch $(STAMP)

build: $(STAMP)
	$(PY) -m fmus.build --dest build/fmus --ssp models.ssp
	$(PY) -m fmus.build3 --dest build/fmus/fmi3 --ssp models-fmi3.ssp

run: build
	$(PY) -m orchestrator scenario models.ssp --output-dir results

test: $(STAMP)
	$(PY) -m pytest -q -p no:cacheprovider tests

# docs/reference/*.md from the FMUs' modelDescriptions (tests/docs/test_reference_fresh.py fails when stale);
# docs/reference/fmi3/ from the FMI 3.0 editions' (models-fmi3.ssp, which build makes; test_reference_fmi3.py)
docs: build
	$(PY) -m orchestrator doc models.ssp --output-dir docs/reference
	if [ -f models-fmi3.ssp ]; then $(PY) -m orchestrator doc models-fmi3.ssp --output-dir docs/reference/fmi3; fi

# the README's figure: the attitude plot that `make run` writes
figure: run
	mkdir -p docs/figures
	cp results/default_attitude.png docs/figures/run_attitude.png

fuzz: $(STAMP)
	COSIM_FUZZ_EXAMPLES=$${COSIM_FUZZ_EXAMPLES:-5000} $(PY) -m pytest -q -p no:cacheprovider tests/integration/test_reliability_fuzz.py tests/unit/test_core_properties.py

bench: build
	$(PY) -m benchmarks.bench --markdown docs/performance.md

lint: $(STAMP)
	$(PY) -m ruff check fmus orchestrator studies campaigns tests benchmarks

clean:
	rm -rf build results .pytest_cache
