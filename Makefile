# Two commands do all the set-up on a fresh machine (each creates .venv/ when it is missing):
#   make demo   the main job: illuminance of the bundled spiral CFL on a desk, summary printed
#   make test   the whole test suite (solver on numpy 1.26 and 2.x, extension build, add-on tests)
PYTHON ?= python3.11
VENV := .venv
PY := $(VENV)/bin/python
VENV2 := .venv-numpy2
PY2 := $(VENV2)/bin/python

.PHONY: demo test test-solver test-numpy2 extension bench clean

$(VENV)/.installed: requirements.txt
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -r requirements.txt
	touch $@

$(VENV2)/.installed: requirements-numpy2.txt
	test -x $(PY2) || $(PYTHON) -m venv $(VENV2)
	$(PY2) -m pip install --quiet -r requirements-numpy2.txt
	touch $@

demo: $(VENV)/.installed
	$(PY) -m solver irradiance --emitter blend_scenes/spiral_cfl.obj --flux-lm 900 \
	    --receivers blend_scenes/desk_points.csv --out out/desk.csv --json out/desk.json
	@echo "results: out/desk.csv, summary: out/desk.json"

extension: $(VENV)/.installed
	$(PY) tools/build_extension.py validate
	$(PY) tools/build_extension.py build --output-dir dist

test: $(VENV)/.installed $(VENV2)/.installed
	$(PY) tools/build_extension.py validate
	$(PY) -m pytest
	$(PY2) -c "import numpy; print('numpy', numpy.__version__)"
	$(PY2) -m pytest -q --ignore=tests/blender -p no:cacheprovider

test-solver: $(VENV)/.installed
	$(PY) -m pytest --ignore=tests/blender

bench: $(VENV)/.installed
	$(PY) bench/run.py

clean:
	rm -rf dist out .pytest_cache
