# Two commands on a fresh machine: `make demo` and `make test`; `make docs` builds the docs site.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
DOCS_STAMP := $(VENV)/.installed-docs

.PHONY: install demo test lint bench results docs clean

$(STAMP): pyproject.toml requirements.lock
	test -d $(VENV) || $(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -r requirements.lock
	$(BIN)/pip install --quiet --no-deps --no-build-isolation -e .
	touch $(STAMP)

install: $(STAMP)

demo: $(STAMP)
	$(BIN)/agvsim layout show --layout paper
	rm -rf runs/demo
	$(BIN)/agvsim train --config training/demo.toml
	$(BIN)/agvsim evaluate --checkpoint runs/demo/checkpoint.pt --episodes 8 --fixed

test: $(STAMP)
	$(BIN)/ruff check agvsim tests
	$(BIN)/python -m pytest

lint: $(STAMP)
	$(BIN)/ruff check agvsim tests
	$(BIN)/ruff format --check agvsim tests

bench: $(STAMP)
	$(BIN)/agvsim bench grid

# The docs extra, pinned apart from requirements.lock so that `make test` installs stay as they are.
$(DOCS_STAMP): $(STAMP) requirements-docs.lock
	$(BIN)/pip install --quiet -r requirements-docs.lock
	touch $(DOCS_STAMP)

docs: $(DOCS_STAMP)
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs build --strict --site-dir site

# Every headline figure and table the docs quote, rerun from fixed seeds into renders/ (about an hour).
results: $(STAMP)
	$(BIN)/agvsim results

clean:
	rm -rf $(VENV) build site *.egg-info
