# Two commands do all the set-up on a fresh machine (each creates .venv/ when it is missing):
#   make demo   the main job: the bundled spiral-CFL-over-a-desk scene computed through the
#               Blender extension (bpy module), summary printed, CSV/EXR/PNG in out/spiral_desk/
#   make test   the whole test suite (solver on numpy 1.26 and 2.x, extension build, add-on tests)
PYTHON ?= python3.11
VENV := .venv
PY := $(VENV)/bin/python
ZIP := dist/hemilux-$(shell sed -n 's/^version *= *"\(.*\)"/\1/p' blender_manifest.toml).zip
VENV2 := .venv-numpy2
PY2 := $(VENV2)/bin/python

.PHONY: demo test test-solver test-numpy2 extension bench clean

$(VENV)/.installed: requirements.txt
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet -r requirements.txt
	touch $@

$(VENV2)/.installed: requirements-numpy2.txt
	test -x $(PY2) || $(PYTHON) -m venv $(VENV2)
	$(PY2) -m pip install --quiet -r requirements-numpy2.txt
	touch $@

demo: $(VENV)/.installed
	$(PY) tools/blender_cli.py compute blend_scenes/spiral_desk.blend --out out/spiral_desk

extension: $(VENV)/.installed
	$(PY) tools/build_extension.py validate
	$(PY) tools/build_extension.py build --output-dir dist

# the add-on tests run against the zip built here, installed into the bpy module
test: $(VENV)/.installed $(VENV2)/.installed extension
	$(PY) tools/build_extension.py validate $(ZIP)
	HEMILUX_ZIP=$(ZIP) $(PY) -m pytest
	$(PY2) -c "import numpy; print('solver tests again on numpy', numpy.__version__)"
	$(PY2) -m pytest -q --ignore=tests/blender -p no:cacheprovider

test-solver: $(VENV)/.installed
	$(PY) -m pytest --ignore=tests/blender

$(VENV)/.bench: $(VENV)/.installed
	$(PY) -m pip install --quiet pyradiance==1.3.1
	touch $@

bench: $(VENV)/.bench
	$(PY) bench/run.py

clean:
	rm -rf dist out .pytest_cache
