# Two commands on a fresh machine: `make demo` and `make test`.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: install demo test lint bench results clean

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

# Every headline figure and table the docs quote, rerun from fixed seeds into renders/ (about an hour).
results: $(STAMP)
	$(BIN)/agvsim results

clean:
	rm -rf $(VENV) build *.egg-info
