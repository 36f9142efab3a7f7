# rheosim developer and lab workflow targets. Every target installs what it needs itself.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
# rheosim's own bytecode, written once: an editable install compiles its sources at every
# process start when the environment forbids writing .pyc (PYTHONDONTWRITEBYTECODE), ~0.1 s
# of each of the demo's 20 commands; compileall writes them all the same
BYTECODE := $(VENV)/.bytecode
SOURCES  := $(wildcard rheosim/*.py rheosim/*/*.py rheosim/*/*/*.py)

.PHONY: install test lint bench demo clean

install: $(STAMP)

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[dev]'
	touch $(STAMP)

$(BYTECODE): $(SOURCES) $(STAMP)
	$(PY) -m compileall -q rheosim
	touch $(BYTECODE)

test: install
	$(PY) -m pytest -q -n 2 tests

lint: install
	$(BIN)/ruff check rheosim tests scripts benchmarks

bench: install $(BYTECODE)
	$(PY) benchmarks/run.py

clean:
	rm -rf $(VENV) out build *.egg-info

# ---- demo: the paper's whole workflow on both sample experiments (owned by the CLI layer) ----
# One file target per step under out/<sample>/, so `make -j2 demo` runs the samples in parallel
# and an interrupted run resumes where it stopped. Copy this pattern for batch runs of your own.
SAMPLES := clay sweets
SCHEDULES := tpa creep cylinder_tpa tpa_large  # texture-analyser tests: a two-cycle TPA (block, cylinder), a creep test (no markers), a TPA at 35 % strain (finite strain)
RHEOSIM := $(BIN)/rheosim
PLOT_PNGS := force.png force_distance.png shapes.png mesh.png  # what simulate --plots draws

# the finite-strain fit (~45 s) is the longest chain: listed first, `make -j2` starts it at once
# and runs every other chain beside it on the second core
LONGEST := tpa_large
demo: $(LONGEST:%=out/%/report/report.md) $(SAMPLES:%=out/%/report/report.md) \
		$(SCHEDULES:%=out/%/report/report.md)
	@echo
	@for s in $(SAMPLES) $(SCHEDULES); do echo "report: out/$$s/report/report.md"; done

# Each PNG is drawn once: the report draws mesh.png (and a schedule's force, force-distance and
# shapes PNGs) from the results file, byte for byte what `mesh --plot` and `simulate --plots`
# draw, so the demo copies them to out/<sample>/mesh.png and out/<schedule>/plots/ instead of
# starting matplotlib twice (~1 s a command)
out/%/mesh.h5: configs/%.yaml $(STAMP) | $(BYTECODE)
	$(RHEOSIM) mesh $< -o $@ -q

out/%/shape_fit.yaml: configs/%.yaml sample_data/%/force.csv sample_data/%/markers.csv out/%/mesh.h5
	$(RHEOSIM) fit-shape $< -o $@ -q

out/%/force_fit_free.yaml: configs/%.yaml out/%/shape_fit.yaml
	$(RHEOSIM) fit-force $< -o $@ --shape-fit out/$*/shape_fit.yaml --free \
		--compare-layers -q

out/%/force_fit_sum.yaml: configs/%.yaml out/%/shape_fit.yaml
	$(RHEOSIM) fit-force $< -o $@ --shape-fit out/$*/shape_fit.yaml -q

out/%/dual_fit.yaml: configs/%.yaml out/%/shape_fit.yaml
	$(RHEOSIM) fit-force $< -o $@ --shape-fit out/$*/shape_fit.yaml --dual-moduli -q

out/%/results.h5: configs/%.yaml out/%/dual_fit.yaml
	$(RHEOSIM) simulate $< -o $@ --material out/$*/dual_fit.yaml -q

out/%/report/report.md: out/%/results.h5 out/%/shape_fit.yaml out/%/force_fit_free.yaml \
		out/%/force_fit_sum.yaml out/%/dual_fit.yaml
	$(RHEOSIM) report $< out/$*/shape_fit.yaml out/$*/force_fit_free.yaml \
		out/$*/force_fit_sum.yaml out/$*/dual_fit.yaml -o out/$*/report -q
	cp out/$*/report/mesh.png out/$*/mesh.png

# schedules: fit-force picks its route (analytic, or the FE model in the loop), simulate reruns
# the fitted model, report adds the texture profile (measured beside simulated); plots/ holds
# the PNGs `simulate --plots out/<schedule>/plots` would draw (the report's, see above)
$(SCHEDULES:%=out/%/fit.yaml): out/%/fit.yaml: configs/%.yaml $(STAMP) | $(BYTECODE)
	$(RHEOSIM) fit-force $< -o $@ -q

$(SCHEDULES:%=out/%/results.h5): out/%/results.h5: configs/%.yaml out/%/fit.yaml
	$(RHEOSIM) simulate $< -o $@ --material out/$*/fit.yaml -q

$(SCHEDULES:%=out/%/report/report.md): out/%/report/report.md: out/%/results.h5 out/%/fit.yaml
	$(RHEOSIM) report $< out/$*/fit.yaml -o out/$*/report -q
	mkdir -p out/$*/plots
	cp $(PLOT_PNGS:%=out/$*/report/%) out/$*/plots/

.PRECIOUS: out/%/mesh.h5 out/%/shape_fit.yaml out/%/force_fit_free.yaml out/%/force_fit_sum.yaml \
	out/%/dual_fit.yaml out/%/results.h5 out/%/fit.yaml
