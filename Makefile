# `make demo` and `make test` do all the set-up on a fresh machine (see tools/setup.sh).
VENV   ?= .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
DEMO   ?= demo
HOUSES ?= 10
SEED   ?= 0
SIZE   ?= 320x256

.PHONY: help setup demo test lint bench clean

help:
	@echo "make setup | demo | test | lint | bench | clean   (setup runs by itself when needed)"
	@echo "The commands live in $(VENV)/bin: run 'source $(VENV)/bin/activate' once per shell, then m3d2 / bsg,"
	@echo "or call them as $(VENV)/bin/m3d2, $(VENV)/bin/bsg, $(VENV)/bin/python (tools/*.py find $(VENV) by themselves)."

$(STAMP): pyproject.toml tools/setup.sh
	VENV=$(VENV) tools/setup.sh

setup: $(STAMP)

test: $(STAMP)
	$(PY) -m ruff check .
	$(VENV)/bin/lint-imports
	$(PY) -m pytest

lint: $(STAMP)
	$(PY) -m ruff check .
	$(VENV)/bin/lint-imports

demo: $(STAMP)
	VENV=$(VENV) DEMO=$(DEMO) HOUSES=$(HOUSES) SEED=$(SEED) SIZE=$(SIZE) tools/demo.sh

bench: $(STAMP)
	for b in bench/bench_*.py; do $(PY) $$b || exit 1; done

clean:
	rm -rf $(DEMO)
