# The two commands of the README: `make demo` (a whole coaching session in simulation) and
# `make test`. Each creates the virtual environment and installs what it needs.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
EXTRAS := robot,link,button,report,dev

.PHONY: demo test install benchmark clean models evaluate

$(BIN)/poppy-coach: setup.py
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e ".[$(EXTRAS)]"
	touch $@

install: $(BIN)/poppy-coach

demo: install
	$(BIN)/poppy-coach demo

# The linter first (settings in pyproject.toml): a second, not worth a test run to find.
test: install
	$(BIN)/ruff check .
	$(BIN)/python -m pytest -q

benchmark: install
	$(BIN)/poppy-coach benchmark

# The shipped exercise models (models/CTK.npz, ELK.npz, RTK.npz) and the Table I of
# docs/analysis.md, from the KERAAL recordings (POPPY_COACH_SHARED overrides their place).
KERAAL ?= $(or $(POPPY_COACH_SHARED),../shared/data)/keraal
models: install
	$(BIN)/poppy-coach learn --index $(KERAAL)/index.csv --models-dir models

evaluate: install
	$(BIN)/poppy-coach evaluate --index $(KERAAL)/index.csv --out docs/table1.md

clean:
	rm -rf $(VENV) build *.egg-info
