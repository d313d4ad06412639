"""`blender -c hemilux ...` where only the bpy module exists (pip install bpy):

    python tools/blender_cli.py compute blend_scenes/spiral_desk.blend --out out/spiral_desk
    python tools/blender_cli.py compute SCENE.blend --out DIR [--save OUT.blend] [--method M]
        [--resolution N] [--tolerance REL] [--emitter NAME[=FLUX] ... [--flux-unit lm|W]]
        [--flux-lm F | --flux-w F] [--receiver NAME ...] [--grid NAME ...]
        [--interreflections | --no-indirect] [--no-escape]

It builds this repository's extension with tools/build_extension.py, installs and enables it in a
Blender user folder (BLENDER_USER_RESOURCES; a temporary one unless you set it), and runs the
same handler as `blender -c hemilux` (addon/cli.py) with the same options and outputs.

Its input is a .blend scene: lamps and receivers are Blender objects, so any format Blender imports
(File > Import: OBJ, PLY, STL, glTF, FBX, ...) works once it is in the scene. The batch solver
without Blender, `python -m solver irradiance|escape`, reads the files directly: meshes as .obj,
.ply, .stl (binary or ASCII) or .3ds (--emitter, --occluder, --receivers), receiver points as a CSV
with the columns x, y, z, nx, ny, nz (',' or ';' separated, decimal points or commas).
"""
from __future__ import annotations

import contextlib
import importlib
import io
import os
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import build_extension  # noqa: E402

MODULE = "bl_ext.user_default.{id}"


def install_extension(work_dir: str) -> str:
    """Build the zip into work_dir, install and enable it in the user_default repository; returns
    the extension's module name. Import bpy only after BLENDER_USER_RESOURCES is set."""
    import bpy

    zip_path = build_extension.build(work_dir, quiet=True)
    with contextlib.redirect_stdout(io.StringIO()):  # Blender's "STATUS Installed ..." line
        ret = bpy.ops.extensions.package_install_files(filepath=str(zip_path), repo="user_default",
                                                       enable_on_install=True)
    if ret != {"FINISHED"}:
        raise SystemExit(f"blender_cli: installing {zip_path} failed ({ret})")
    return MODULE.format(id=build_extension.manifest_version()[0])


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    with tempfile.TemporaryDirectory(prefix="hemilux-cli-") as tmp:
        os.environ.setdefault("BLENDER_USER_RESOURCES", os.path.join(tmp, "blender"))
        module = install_extension(os.path.join(tmp, "dist"))
        cli = importlib.import_module(module + ".addon.cli")
        return cli.main(argv, cli.PROGS["python"])


if __name__ == "__main__":
    sys.exit(main())
