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

# Serves on the embedded default: a SQLite file teachd.db here, http://127.0.0.1:8470.
# Create a key first: .venv/bin/teachd keys create --create --tenant lab  (or RUN_ARGS=--dev for loopback without keys).
run: $(STAMP)
	$(VENV)/bin/teachd serve $(RUN_ARGS)

test: $(STAMP)
	$(PY) -m pytest $(PYTEST_ARGS)

# The thesis reproductions; rewrites their sections of docs/benchmarks.md from this run.
bench: $(STAMP)
	mkdir -p results
	$(VENV)/bin/teachd bench sequence --quiet --compare-reference --out results/fig3_7.json --plot results/fig3_7.png > results/fig3_7.txt
	$(VENV)/bin/teachd bench estimators --quiet --out results/figA_5.json --plot results/figA_5.png > results/figA_5.txt
	$(VENV)/bin/teachd bench continuous --quiet --compare-reference --out results/fig5_3.json --plot results/fig5_3.png > results/fig5_3.txt
	$(VENV)/bin/teachd fit-adaptive --out results/fit_adaptive.json
	$(PY) benchmarks/sequence_docs.py
	cat results/fig3_7.txt results/figA_5.txt results/fig5_3.txt

# The HTTP contract, regenerated from the app (tests/api/test_openapi.py checks the file matches).
openapi: $(STAMP)
	$(PY) -m server.api.contract > openapi.yaml

# ruff over all the code; mypy over the daemon (configured in pyproject.toml). .ci/run runs it before the tests.
lint: $(STAMP)
	$(VENV)/bin/ruff check server sim clients tests benchmarks
	$(VENV)/bin/mypy server

clean:
	rm -rf $(VENV) results .pytest_cache
