"""Tests of the add-on as users get it: the zip built by tools/build_extension.py (or $HEMILUX_ZIP),
installed into the bpy module's sandboxed user folder. Skipped when bpy is not installed.

BLENDER_USER_RESOURCES is set here, before anything imports bpy, so no test touches the real
Blender configuration; each test starts from read_homefile(use_empty=True), which keeps the
extension enabled (read_factory_settings would not).
"""
import atexit
import importlib
import os
import shutil
import sys
import tempfile
from pathlib import Path

import pytest

_USER = tempfile.mkdtemp(prefix="hemilux-test-user-")
atexit.register(shutil.rmtree, _USER, True)
os.environ["BLENDER_USER_RESOURCES"] = _USER
ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(Path(__file__).resolve().parent))  # the tests' helpers: scenes.py

try:
    import bpy
except ImportError:
    bpy = None
    collect_ignore_glob = ["test_*.py"]
else:
    from addon_scenes import MODULE


@pytest.fixture(scope="session")
def extension(tmp_path_factory):
    """The installed extension's package (bl_ext.user_default.hemilux), from the zip in
    $HEMILUX_ZIP (CI tests the artefact it built) or from a fresh build of this checkout."""
    zip_path = os.environ.get("HEMILUX_ZIP")
    if not zip_path:
        sys.path.insert(0, str(ROOT / "tools"))
        import build_extension

        zip_path = build_extension.build(tmp_path_factory.mktemp("dist"), quiet=True)
    ret = bpy.ops.extensions.package_install_files(filepath=str(zip_path), repo="user_default",
                                                   enable_on_install=True)
    assert ret == {"FINISHED"}
    return importlib.import_module(MODULE)


@pytest.fixture(autouse=True)
def empty_scene(extension):
    bpy.ops.wm.read_homefile(use_empty=True)
