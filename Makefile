# Two commands do all the set-up on a fresh machine (each creates .venv/ when it is missing):
#   make demo   the main job: the bundled spiral-CFL-over-a-desk scene computed through the
#               Blender extension (bpy module), summary printed, CSV/EXR/PNG in out/spiral_desk/
#   make test   the whole test suite (solver on numpy 1.26 and 2.x, extension build, add-on tests
#               and the bundled scene's batch run on Blender 5.0.1 and on 4.2 LTS in .venv-bpy42/)
# For the inner loop: make test-fast (the solver tests without the slow ones, on the built .venv/).
PYTHON ?= python3.11
VENV := .venv
PY := $(VENV)/bin/python
ZIP := dist/hemilux-$(shell sed -n 's/^version *= *"\(.*\)"/\1/p' blender_manifest.toml).zip
VENV2 := .venv-numpy2
PY2 := $(VENV2)/bin/python
VENV42 := .venv-bpy42
PY42 := $(VENV42)/bin/python
BATCH_OUT := out/ci

.PHONY: demo test test-fast test-solver test-numpy2 test-bpy42 extension blend-scenes bench clean

$(VENV)/.installed: requirements.txt
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet -r requirements.txt
	touch $@

$(VENV2)/.installed: requirements-numpy2.txt
	test -x $(PY2) || $(PYTHON) -m venv $(VENV2)
	$(PY2) -m pip install --quiet -r requirements-numpy2.txt
	touch $@

$(VENV42)/.installed: requirements-bpy42.txt
	test -x $(PY42) || $(PYTHON) -m venv $(VENV42)
	$(PY42) -m pip install --quiet -r requirements-bpy42.txt
	touch $@

demo: $(VENV)/.installed
	$(PY) tools/blender_cli.py compute blend_scenes/spiral_desk.blend --out out/spiral_desk

extension: $(VENV)/.installed
	$(PY) tools/build_extension.py validate
	$(PY) tools/build_extension.py build --output-dir dist

# the add-on tests run against the zip built here, installed into the bpy module; the bundled
# scene's batch run on 5.0 (tests/blender/test_bundled_batch.py) leaves its outputs in
# $(BATCH_OUT)/bpy-5.0, which the run on 4.2 must reproduce exactly; --durations=25 lists the 25
# slowest tests at the end of the main run
test: $(VENV)/.installed $(VENV2)/.installed $(VENV42)/.installed extension
	sh tools/install_test_libs.sh
	rm -rf $(BATCH_OUT)
	$(PY) tools/build_extension.py validate $(ZIP)
	HEMILUX_ZIP=$(ZIP) HEMILUX_BATCH_OUT=$(BATCH_OUT)/bpy-5.0 $(PY) -m pytest --durations=25
	$(PY2) -c "import numpy; print('solver tests again on numpy', numpy.__version__)"
	$(PY2) -m pytest -q --ignore=tests/blender -p no:cacheprovider
	$(MAKE) --no-print-directory test-bpy42 HEMILUX_BATCH_REFERENCE=$(BATCH_OUT)/bpy-5.0

# Blender 4.2 LTS: the same zip validated by 4.2's extension tool, then tests/blender only
# (the solver tests do not depend on Blender)
test-bpy42: $(VENV42)/.installed
	test -f $(ZIP) || $(MAKE) --no-print-directory extension
	$(PY42) tools/build_extension.py validate
	$(PY42) tools/build_extension.py validate $(ZIP)
	HEMILUX_ZIP=$(ZIP) HEMILUX_BATCH_OUT=$(BATCH_OUT)/bpy-4.2 $(PY42) -m pytest -q -p no:cacheprovider tests/blender

# the bundled .blend files are written by Blender 4.2, so that every supported version opens them
blend-scenes: $(VENV42)/.installed
	$(PY42) blend_scenes/make_blend_scenes.py

# the inner loop: the solver tests without those marked @pytest.mark.slow, on the
# environment make test or make demo built: nothing is installed, no zip, no Blender tests
test-fast:
	@test -x $(PY) || { echo "make test-fast: no $(PY); run make test (or make demo) first" >&2; exit 2; }
	$(PY) -m pytest -q -m "not slow" --ignore=tests/blender --durations=25

test-solver: $(VENV)/.installed
	sh tools/install_test_libs.sh
	$(PY) -m pytest --ignore=tests/blender

$(VENV)/.bench: $(VENV)/.installed
	$(PY) -m pip install --quiet pyradiance==1.3.1
	touch $@

bench: $(VENV)/.bench
	$(PY) bench/run.py

clean:
	rm -rf dist out .pytest_cache
