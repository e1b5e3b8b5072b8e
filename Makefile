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

BLEND  := sample_scenes/sample_satellite.blend
PASS   := --tle sample_scenes/tles/leo_2024-10.tle --name "ISS (ZARYA)" --site "Siding Spring" \
          --start 2024-10-07T18:43:00Z --end 2024-10-07T18:55:00Z --step-s 2

## The main job:
##  1. the paper's analyses (Figs. 2-5) into $(OUT)/paper with summary.md;
##  2. the sample satellite in its three attitudes: EXR + PNG previews + report, $(OUT)/render;
##  3. one pass keyframed in Blender and its polarimetric light curve, $(OUT)/pass;
##  4. the four polarizer images of attitude 1 through a simulated detector -> DOP/fusion
##     (the paper's Sec. VI), $(OUT)/polarimetry.
demo: $(STAMP)
	$(PY) -m leopol_addon paper --out $(OUT)/paper
	$(PY) tools/leopol_bpy.py render $(BLEND) --out $(OUT)/render --attitude all --spp 4
	$(PY) tools/leopol_bpy.py pass --blend $(BLEND) $(PASS) --save $(OUT)/pass/pass.blend
	$(PY) tools/leopol_bpy.py lightcurve --blend $(BLEND) $(PASS) --out $(OUT)/pass
	$(PY) -m leopol_addon polarimetry --from-exr $(OUT)/render/attitude_1/render.exr \
	    --photons 5000 --read-noise 5 --out $(OUT)/polarimetry
	@echo "leopol demo: outputs in $(OUT)/ (paper/summary.md, render/*/render_report.md)"

## The whole test suite (pytest) and the linter.
test: $(STAMP)
	$(PY) -m ruff check .
	$(PY) -m pytest -q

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
