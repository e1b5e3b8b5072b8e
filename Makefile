# leopol: one-command set-up, demo, tests, distribution and benchmarks.
# Every target creates/uses the virtual environment .venv (Python 3.11) in the checkout.
# System packages: tools/system-packages.txt (the one list; tools/bootstrap.sh installs the
# missing ones as root, or names them and the apt-get command otherwise; .ci/run uses it too).

PYTHON ?= python3.11
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
OUT    ?= out

.PHONY: venv sysdeps demo test lint dist bench clean

$(STAMP): requirements.txt requirements-dev.txt
	@v=$$($(PYTHON) -c 'import platform; print(platform.python_version())' 2>/dev/null) || { \
	    echo "leopol: $(PYTHON) not found (or it does not run): install Python 3.11 (Debian:" \
	    "sudo apt-get install python3.11 python3.11-venv) or run make PYTHON=/path/to/python3.11"; \
	    exit 1; }; case $$v in 3.11.*) ;; *) echo "leopol: $(PYTHON) is Python $$v; bpy 5.0.1" \
	    "needs 3.11: run make PYTHON=/path/to/python3.11"; exit 1;; esac
	@test -x $(PY) || $(PYTHON) -m venv $(VENV) >$(VENV).log 2>&1 || { rm -rf $(VENV); echo \
	    "leopol: $(PYTHON) -m venv failed: $$(tail -n 1 $(VENV).log) (Debian: sudo apt-get" \
	    "install python3.11-venv)"; exit 1; }
	@rm -f $(VENV).log
	@echo "leopol: installing requirements-dev.txt into $(VENV) (log: $(VENV)/pip.log)"
	@$(PY) -m pip install --upgrade pip >$(VENV)/pip.log 2>&1 || true
	@$(PY) -m pip install -r requirements-dev.txt >>$(VENV)/pip.log 2>&1 || { echo "leopol:" \
	    "pip could not install requirements-dev.txt: $$(grep -m 1 -E '^ERROR|Error' \
	    $(VENV)/pip.log || tail -n 1 $(VENV)/pip.log) (no network or no wheel for this" \
	    "platform? full log: $(VENV)/pip.log)"; exit 1; }
	@touch $(STAMP)

venv: $(STAMP)

## System packages (tools/system-packages.txt): installed as root, else named; never fails
## locally (the tests that need a missing one skip with the reason; under CI=true they fail).
sysdeps:
	@bash tools/bootstrap.sh

BLEND  := sample_scenes/sample_satellite.blend
PASS   := --tle sample_scenes/tles/leo_2024-10.tle --name "ISS (ZARYA)" --site "Siding Spring" \
          --start 2024-10-07T18:43:00Z --end 2024-10-07T18:55:00Z --step-s 2

## The main job:
##  1. the paper's analyses (Figs. 2-5) into $(OUT)/paper with summary.md;
##  2. the sample satellite in its three attitudes: EXR + PNG previews + report, $(OUT)/render;
##  3. one pass keyframed in Blender and its polarimetric light curve, $(OUT)/pass;
##  4. the four polarizer images of attitude 1 through a simulated detector -> DOP/fusion
##     (the paper's Sec. VI), $(OUT)/polarimetry.
## Steps 2-4 need the bpy module: if it does not import, they are skipped with the reason.
demo: sysdeps $(STAMP)
	$(PY) -m leopol_addon paper --out $(OUT)/paper
	@if $(PY) tools/check_env.py bpy; then \
	    set -e; set -x; \
	    $(PY) tools/leopol_bpy.py render $(BLEND) --out $(OUT)/render --attitude all --spp 4; \
	    $(PY) tools/leopol_bpy.py pass --blend $(BLEND) $(PASS) --save $(OUT)/pass/pass.blend; \
	    $(PY) tools/leopol_bpy.py lightcurve --blend $(BLEND) $(PASS) --out $(OUT)/pass; \
	    $(PY) -m leopol_addon polarimetry --from-exr $(OUT)/render/attitude_1/render.exr \
	        --photons 5000 --read-noise 5 --out $(OUT)/polarimetry; \
	    echo "leopol demo: outputs in $(OUT)/ (paper/summary.md, render/*/render_report.md)"; \
	else \
	    echo "leopol demo: the render, the pass, the light curve and the polarimetry need the" \
	         "bpy module (line above): skipped; outputs in $(OUT)/paper (summary.md)"; \
	fi

## The whole test suite (pytest) and the linter. pytest's exit 5 (no test collected) fails.
test: sysdeps $(STAMP)
	$(PY) -m ruff check .
	@$(PY) -m pytest -q; rc=$$?; [ $$rc != 5 ] || echo "leopol: pytest collected no test" \
	    "(exit 5): that is a failure"; exit $$rc

lint: $(STAMP)
	$(PY) -m ruff check .

dist: $(STAMP)
	$(PY) tools/build_dist.py

## Benchmarks (figures printed and written to bench/results/, linked from README).
bench: $(STAMP)
	$(PY) bench/bench_pbrdf.py
	$(PY) bench/bench_render.py
	$(PY) bench/bench_speed_accuracy.py
	$(PY) bench/bench_lightcurve.py
	$(PY) bench/bench_campaign.py

clean:
	rm -rf $(OUT) dist build .pytest_cache .ruff_cache
