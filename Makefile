# cuegraph: `make demo` and `make test` set up the venv from pyproject.toml, then run.
PYTHON ?= python3.11
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: setup demo test lint bench clean

setup: $(STAMP)

$(STAMP): pyproject.toml constraints.txt
	@command -v $(PYTHON) >/dev/null 2>&1 || { echo "needs $(PYTHON) on PATH"; exit 1; }
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -c constraints.txt -e '.[dev]'
	@touch $(STAMP)

demo: setup
	$(BIN)/cuegraph run pipelines/demo.yaml

test: setup
	$(BIN)/python -m pytest -n 2 --dist loadfile -q

lint: setup
	$(BIN)/ruff check engine nodes tests bench
	$(BIN)/ruff format --check engine nodes tests bench

bench: setup
	$(BIN)/python bench/engine.py
	$(BIN)/python bench/track.py
	$(BIN)/python bench/render.py
	$(BIN)/python bench/rerun.py
	$(BIN)/python bench/batch.py

clean:
	rm -rf .cuegraph out bench/results
