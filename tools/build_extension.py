"""Validate and build the hemilux extension zip with Blender's own extension tool.

    python tools/build_extension.py validate               # the source tree (manifest, tags, files)
    python tools/build_extension.py build --output-dir dist # -> dist/hemilux-<version>.zip

Blender's builder is `bl_pkg/cli/blender_ext.py`, a stdlib-only script shipped inside Blender. It is
run with this Python from the installed `bpy` wheel (found without importing bpy), with Blender's tag
list from `_bpy_internal/extensions/tags.py` so that the tags are checked as Blender checks them.
Without the bpy module, a `blender` binary on PATH (or $BLENDER) is used: `blender -c extension ...`.
Nothing of Blender is copied into this repository.
"""
from __future__ import annotations

import argparse
import glob
import importlib.util
import os
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def _bpy_scripts_dir() -> Path | None:
    """<site-packages>/bpy/<version>/scripts of the installed bpy wheel, or None."""
    spec = importlib.util.find_spec("bpy")
    if spec is None or not spec.submodule_search_locations:
        return None
    for pkg in spec.submodule_search_locations:
        hits = sorted(glob.glob(os.path.join(pkg, "*", "scripts", "addons_core", "bl_pkg", "cli",
                                             "blender_ext.py")))
        if hits:
            return Path(hits[-1]).parents[3]
    return None


def _command(args: list[str]) -> list[str]:
    """The command line that runs Blender's extension tool with `args`."""
    scripts = _bpy_scripts_dir()
    if scripts is not None:
        tool = scripts / "addons_core" / "bl_pkg" / "cli" / "blender_ext.py"
        tags = scripts / "modules" / "_bpy_internal" / "extensions" / "tags.py"
        return [sys.executable, str(tool), *args, "--valid-tags", str(tags)]
    blender = os.environ.get("BLENDER") or shutil.which("blender")
    if blender:  # Blender passes its own tag list by default
        return [blender, "--factory-startup", "-c", "extension", *args]
    raise SystemExit("build_extension: neither the bpy module nor a blender binary was found "
                     "(pip install bpy, or set BLENDER=/path/to/blender)")


def _run(args: list[str], quiet: bool = False) -> None:
    """Run Blender's extension tool; quiet: show its output only when it fails."""
    proc = subprocess.run(_command(args), cwd=ROOT, capture_output=quiet, text=True)
    if proc.returncode:
        if quiet:
            sys.stderr.write(proc.stdout + proc.stderr)
        raise SystemExit(f"build_extension: Blender's extension tool failed ({proc.returncode})")


def manifest_version() -> tuple[str, str]:
    """(id, version) from blender_manifest.toml."""
    import tomllib

    with open(ROOT / "blender_manifest.toml", "rb") as f:
        m = tomllib.load(f)
    return m["id"], m["version"]


def validate(path: str | os.PathLike = ROOT) -> None:
    """Validate a source folder or a built zip; raises SystemExit when Blender's tool rejects it."""
    _run(["validate", str(path)])


def build(output_dir: str | os.PathLike = ROOT / "dist", quiet: bool = False) -> Path:
    """Build <output_dir>/<id>-<version>.zip and return its path."""
    out = Path(output_dir).resolve()
    out.mkdir(parents=True, exist_ok=True)
    ext_id, version = manifest_version()
    zip_path = out / f"{ext_id}-{version}.zip"
    _run(["build", "--source-dir", str(ROOT), "--output-filepath", str(zip_path)], quiet)
    if not zip_path.is_file():
        raise SystemExit(f"build_extension: {zip_path} was not written")
    return zip_path


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python tools/build_extension.py", description=__doc__.split("\n")[0])
    sub = p.add_subparsers(dest="cmd", required=True)
    v = sub.add_parser("validate", help="validate the source tree or a built zip")
    v.add_argument("path", nargs="?", default=str(ROOT))
    b = sub.add_parser("build", help="build the extension zip")
    b.add_argument("--output-dir", default=str(ROOT / "dist"))
    a = p.parse_args(argv)
    if a.cmd == "validate":
        validate(a.path)
    else:
        print(build(a.output_dir))
    return 0


if __name__ == "__main__":
    sys.exit(main())
