# Every target bootstraps .venv from scratch when it is missing or stale (idempotent).
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test bench lint install clean fmu-example example-recorded

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	touch $(STAMP)

install: $(STAMP)

demo: $(STAMP)
	$(BIN)/bayesval demo

test: $(STAMP)
	$(BIN)/python -m pytest -q

bench: $(STAMP)
	$(BIN)/python bench/run.py

# the open reference and the single-track model as FMUs next to the example studies that use them
# (not committed: build products)
fmu-example: $(STAMP)
	$(BIN)/bayesval export-fmu --model reference --out examples/truck_reference.fmu
	$(BIN)/bayesval export-fmu --model abstract --out examples/single_track.fmu

# recorded runs of examples/recorded/ (MDF4 and CSV, generated from the built-in reference)
example-recorded: $(STAMP)
	$(BIN)/python scripts/make_recorded_example.py

lint: $(STAMP)
	$(BIN)/ruff check src tests bench examples scripts

clean:
	rm -rf $(VENV) build *.egg-info src/*.egg-info
