"""Tests of the add-on as users get it: the zip built by tools/build_extension.py (or $HEMILUX_ZIP),
installed into the bpy module's sandboxed user folder. Skipped when bpy is not installed.

Each environment tests with its own bpy (.venv: 5.0.1, .venv-bpy42: 4.2 LTS; `make test` runs
both): the zip is $HEMILUX_ZIP when set (CI installs the one artefact it built into every
version), otherwise one built from this checkout by the running environment's own Blender
extension tool. The header of the pytest run names the Blender version and the zip.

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
import zipfile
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


def pytest_report_header(config):
    if bpy is None:
        return "tests/blender: skipped, no bpy module"
    return (f"tests/blender: Blender {bpy.app.version_string} (bpy module), zip: "
            f"{os.environ.get('HEMILUX_ZIP') or 'built from this checkout by this bpy'}")


def _stale_members(zip_path):
    """The zip's Python files whose text differs from this checkout's (or that it no longer has)."""
    with zipfile.ZipFile(zip_path) as z:
        return [n for n in z.namelist() if n.endswith(".py")
                and (not (ROOT / n).is_file() or z.read(n) != (ROOT / n).read_bytes())]


@pytest.fixture(scope="session")
def extension(tmp_path_factory):
    """The installed extension's package (bl_ext.user_default.hemilux), from the zip in
    $HEMILUX_ZIP (CI tests the artefact it built) or from a fresh build of this checkout."""
    zip_path = os.environ.get("HEMILUX_ZIP")
    if zip_path:
        assert os.path.isfile(zip_path), f"HEMILUX_ZIP={zip_path}: no such file"
        stale = _stale_members(zip_path)
        assert not stale, f"HEMILUX_ZIP={zip_path} is older than this checkout ({stale[:3]}): rebuild it"
    else:
        sys.path.insert(0, str(ROOT / "tools"))
        import build_extension

        zip_path = build_extension.build(tmp_path_factory.mktemp("dist"), quiet=True)
    ret = bpy.ops.extensions.package_install_files(filepath=str(zip_path), repo="user_default",
                                                   enable_on_install=True)
    assert ret == {"FINISHED"}
    module = importlib.import_module(MODULE)
    # the code under test is the installed copy, not this checkout (which is on sys.path too)
    assert Path(module.__file__).resolve().is_relative_to(Path(_USER).resolve()), module.__file__
    return module


@pytest.fixture(autouse=True)
def empty_scene(extension):
    bpy.ops.wm.read_homefile(use_empty=True)
