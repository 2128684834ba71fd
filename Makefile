# CoDrive: `make install` once, then `make run` (default scenario, offline) and `make test`.
PY ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
export LITELLM_LOCAL_MODEL_COST_MAP := True

.PHONY: install install-light run test bench docs golden golden-update clean

$(BIN)/python:
	$(PY) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip

install: $(BIN)/python  ## everything: CLIP memory, CasADi reference, Ray, tests
	$(BIN)/pip install --quiet -e ".[all]"
	$(BIN)/python -m codrive_cli.warmup  # compile the numba kernels now, not during the first run

install-light: $(BIN)/python  ## rule-based and VLM runs without torch, casadi or ray
	$(BIN)/pip install --quiet -e ".[test]"
	$(BIN)/python -m codrive_cli.warmup

run:
	$(BIN)/codrive run scenarios/default.yaml

test:
	$(BIN)/python -m pytest -q -n 2 tests

bench:
	$(BIN)/python benchmarks/run_all.py

docs:  ## the documentation site (MkDocs + Material, API pages from the docstrings) into site/
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs build --strict

golden:  ## every golden episode against golden/expected; GOLDEN_ARGS="--fast -j 2" for fewer, faster
	$(BIN)/python golden/run.py --check $(GOLDEN_ARGS)

golden-update:  ## store the current results: a deliberate behaviour change, in its own commit saying why
	$(BIN)/python golden/run.py --update $(GOLDEN_ARGS)

clean:
	rm -rf .pytest_cache "$${XDG_CACHE_HOME:-$$HOME/.cache}/codrive/numba"
