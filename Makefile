# CoDrive: `make install` once, then `make run` (default scenario, offline) and `make test`.
PY ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
UV := $(BIN)/uv
UV_VERSION := 0.13.8
LOCK := requirements.lock
export LITELLM_LOCAL_MODEL_COST_MAP := True
# uv reads no pip configuration: hand it the wheel folders and indexes pip is set up with here (none: the default index alone)
pip_config = $(shell $(PY) -m pip config get global.$(1) 2>/dev/null)
SOURCES = $(addprefix --find-links=,$(call pip_config,find-links)) \
          $(addprefix --extra-index-url=,$(call pip_config,extra-index-url)) --index-strategy=unsafe-best-match

.PHONY: install install-light lock run test bench docs golden golden-update clean

$(UV):
	$(PY) -m venv $(VENV)
	$(BIN)/pip install --quiet --disable-pip-version-check uv==$(UV_VERSION)

install: $(UV)  ## everything at the versions of requirements.lock: CLIP memory, CasADi reference, Ray, tests
	$(UV) pip sync --python $(BIN)/python $(SOURCES) $(LOCK)
	$(UV) pip install --python $(BIN)/python --no-deps --no-build-isolation -e .
	$(BIN)/python -m codrive_cli.warmup  # compile the numba kernels now, not during the first run

install-light: $(UV)  ## rule-based and VLM runs without torch, casadi or ray, at the lock's versions
	$(UV) pip install --python $(BIN)/python $(SOURCES) --constraint $(LOCK) -e ".[test]"
	$(BIN)/python -m codrive_cli.warmup

lock: $(UV)  ## after a change to the dependencies in pyproject.toml: resolve again, keeping every pin that fits
	$(UV) pip compile --python $(BIN)/python $(SOURCES) --extra all --no-annotate \
	    --custom-compile-command "make lock" pyproject.toml -o $(LOCK)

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
