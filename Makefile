# leopol: one-command set-up, demo, tests, distribution and benchmarks.
# Every target creates/uses the virtual environment .venv (Python 3.11) in the checkout.

PYTHON ?= python3.11
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
OUT    ?= out

.PHONY: venv demo test lint dist bench clean

$(STAMP): requirements.txt requirements-dev.txt
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -r requirements-dev.txt
	@touch $(STAMP)

venv: $(STAMP)

## The main job: the paper's analyses (Figs. 2-5) into $(OUT)/paper with summary.md.
demo: $(STAMP)
	$(PY) -m leopol_addon paper --out $(OUT)/paper

## The whole test suite (pytest) and the linter.
test: $(STAMP)
	$(PY) -m ruff check .
	$(PY) -m pytest -q

lint: $(STAMP)
	$(PY) -m ruff check .

dist: $(STAMP)
	$(PY) tools/build_dist.py

bench: $(STAMP)
	$(PY) bench/bench_pbrdf.py

clean:
	rm -rf $(OUT) dist build .pytest_cache .ruff_cache
