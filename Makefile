# The two commands of the README, each creating the virtual environment it needs.
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin

.PHONY: test book test-slow crosscheck clean

$(BIN)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e ".[dev,book]"
	touch $@

test: $(BIN)/.installed
	$(BIN)/python -m pytest -q

test-slow: $(BIN)/.installed
	$(BIN)/python -m pytest -q --run-slow

book: $(BIN)/.installed
	$(BIN)/jupyter-book build book/

crosscheck: $(BIN)/.installed
	$(BIN)/python benchmarks/crosscheck_sb3_defaults.py

clean:
	rm -rf _build .pytest_cache
