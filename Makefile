# rheosim developer and lab workflow targets. Every target installs what it needs itself.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: install test lint bench demo clean

install: $(STAMP)

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[dev]'
	touch $(STAMP)

test: install
	$(PY) -m pytest -q -n 2 tests

lint: install
	$(BIN)/ruff check rheosim tests scripts benchmarks

bench: install
	$(PY) benchmarks/run.py

clean:
	rm -rf $(VENV) out build *.egg-info
