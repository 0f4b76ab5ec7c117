# The two commands of the README: `make demo` (a whole coaching session in simulation) and
# `make test`. Each creates the virtual environment and installs what it needs.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
EXTRAS := robot,link,button,report,dev

.PHONY: demo test install benchmark clean

$(BIN)/poppy-coach: setup.py
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e ".[$(EXTRAS)]"
	touch $@

install: $(BIN)/poppy-coach

demo: install
	$(BIN)/poppy-coach demo

test: install
	$(BIN)/python -m pytest -q

benchmark: install
	$(BIN)/poppy-coach benchmark

clean:
	rm -rf $(VENV) build *.egg-info
