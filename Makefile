# The two commands of the README, each creating the virtual environment it needs.
# bash: a book target pipes the build through tee and must fail when the build does.
SHELL := bash
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin

.PHONY: test book book-smoke notebooks-smoke lab test-slow crosscheck clean

$(BIN)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e ".[dev,book]"
	touch $@

# tests/experiments/test_store.py runs in a process of its own: in one process after the rest of the
# suite, XLA aborted while compiling one of its programs (four full runs out of four, the
# same test; the file alone always passes). The rest runs in one worker per core
# (pytest-xdist), a file to a worker, since most of its time is XLA compiling tiny agents
# on one thread; the slowest tests are listed at the end.
TEST_WORKERS ?= auto
test: $(BIN)/.installed
	$(BIN)/python -m pytest -q -n $(TEST_WORKERS) --dist loadfile --durations=15 --ignore=tests/experiments/test_store.py
	$(BIN)/python -m pytest -q tests/experiments/test_store.py

test-slow: $(BIN)/.installed
	$(BIN)/python -m pytest -q --run-slow

# jupyter-cache keys a chapter on its own cells alone: when anything in the results folder
# the chapters read (DDPG_RESULTS, else results/; -L follows a folder of links) or in the
# code they import (ddpg/, tasks/) is newer than a build's execution cache, drop that cache
# so the chapters show the new results and code, and Sphinx's environment beside it
# (.doctrees), which otherwise re-reads, and so re-runs, only the chapters whose source
# changed.
define fresh_cache
	@if [ -d $(1) ] && [ -n "$$(find -L "$${DDPG_RESULTS:-results}" ddpg tasks -newer $(1) \
	  -not -path '*/__pycache__*' -print -quit 2>/dev/null)" ]; then \
	  echo "results or code changed since the last build: re-running the chapters"; \
	  rm -rf $(1) $(dir $(1)).doctrees; fi
endef

# The book: full-profile results where committed, else smoke runs (see the README).
# Each build's log goes to check_book, which fails on a value a page asked for and did
# not get (the build itself only warns); book_metrics then prints each page's prose
# measures (words, long sentences, sentences repeated across pages) and fails the full
# build on a sentence that stands on two pages. The smoke build only prints them.
book: $(BIN)/.installed
	$(call fresh_cache,_build/.jupyter_cache)
	@mkdir -p _build
	set -o pipefail; $(BIN)/jupyter-book build book/ 2>&1 | tee _build/build.log
	$(BIN)/python scripts/check_book.py _build/html --log _build/build.log
	$(BIN)/python scripts/book_metrics.py _build/html --fail-on-repeats

# What CI builds: every chapter on the smoke profile, into its own folder.
book-smoke: $(BIN)/.installed
	$(call fresh_cache,_build/smoke/_build/.jupyter_cache)
	@mkdir -p _build/smoke
	set -o pipefail; DDPG_BOOK_PROFILE=smoke $(BIN)/jupyter-book build book/ \
	  --path-output _build/smoke 2>&1 | tee _build/smoke/build.log
	DDPG_BOOK_PROFILE=smoke $(BIN)/python scripts/check_book.py _build/smoke/_build/html \
	  --log _build/smoke/build.log
	$(BIN)/python scripts/book_metrics.py _build/smoke/_build/html

# Every chapter executed as a notebook, as JupyterLab runs it, on the smoke results that
# book-smoke stored (tests/book/test_notebooks.py, two kernels at a time), then the
# playground run in JupyterLab in headless Chromium (tests/book/test_lab_browser.py).
notebooks-smoke: $(BIN)/.installed-lab
	DDPG_BOOK_PROFILE=smoke $(BIN)/python -m pytest -q -n 2 tests/book/test_notebooks.py \
	  --run-notebooks
	DDPG_BOOK_PROFILE=smoke $(BIN)/python -m pytest -q tests/book/test_lab_browser.py \
	  --run-notebooks

# JupyterLab on the chapters: the lab extra, the environment's kernel as "ddpg-thesis", the
# chapters (MyST Markdown) opened as notebooks by jupytext, served on 127.0.0.1 with a
# token (printed in the URL). Saving a chapter writes its text only: MyST Markdown holds no
# outputs.
LAB_SETTINGS := $(VENV)/share/jupyter/lab/settings
$(BIN)/.installed-lab: $(BIN)/.installed
	$(BIN)/python -m pip install --quiet -e ".[dev,book,lab]"
	$(BIN)/python -m ipykernel install --sys-prefix --name ddpg-thesis --display-name "ddpg-thesis"
	mkdir -p $(LAB_SETTINGS)
	printf '%s\n' '{"@jupyterlab/docmanager-extension:plugin": {"defaultViewers":' \
	  '{"markdown": "Jupytext Notebook", "myst": "Jupytext Notebook"}},' \
	  '"@jupyterlab/apputils-extension:notification": {"fetchNews": "false"}}' \
	  > $(LAB_SETTINGS)/overrides.json
	touch $@

LAB_PORT ?= 8888
# Jupyter refuses to run as root unless told (a container's only user often is root).
LAB_ROOT := $(if $(filter 0,$(shell id -u)),--allow-root,)
lab: $(BIN)/.installed-lab
	$(BIN)/jupyter lab --ServerApp.ip=127.0.0.1 --ServerApp.port=$(LAB_PORT) \
	  --ServerApp.root_dir=book --no-browser $(LAB_ROOT)

crosscheck: $(BIN)/.installed
	$(BIN)/python benchmarks/crosscheck_sb3_defaults.py

clean:
	rm -rf _build .pytest_cache
