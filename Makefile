# The two commands of the README: `make run` and `make test`. Both set up
# everything they need from a bare clone: a virtualenv at .venv and the package.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed

.PHONY: run test bench install clean lint openapi

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[dev,postgres,rl]'
	touch $(STAMP)

install: $(STAMP)

run: $(STAMP)
	$(VENV)/bin/teachd bench sequence --out results/fig3_7.json --plot results/fig3_7.png

test: $(STAMP)
	$(PY) -m pytest $(PYTEST_ARGS)

bench: $(STAMP)
	$(VENV)/bin/teachd bench sequence --out results/fig3_7.json --plot results/fig3_7.png
	$(VENV)/bin/teachd bench estimators --out results/figA_5.json --plot results/figA_5.png

# The HTTP contract, regenerated from the app (tests/api/test_openapi.py checks the file matches).
openapi: $(STAMP)
	$(PY) -m server.api.openapi > openapi.yaml

lint: $(STAMP)
	$(VENV)/bin/ruff check server sim clients tests

clean:
	rm -rf $(VENV) results .pytest_cache
