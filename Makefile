# Two entry points for a fresh machine:
#   make demo   set up .venv, run the whole chain on data/demo, write reports/demo/
#   make test   set up .venv, run the test suite
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test bench clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e '.[test]'
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/pipeline demo

test: $(STAMP)
	$(BIN)/python -m pytest -q tests

bench: $(STAMP)
	$(BIN)/pipeline bench sim
	$(BIN)/pipeline bench fit
	$(BIN)/pipeline bench track
	$(BIN)/pipeline bench stability

clean:
	rm -rf $(VENV) build *.egg-info
