"""Single-channel float32 OpenEXR images (lightmaps), row 0 = top.

Writes go through the OpenEXR Python bindings (pip `openexr` 3.x) when importable, otherwise
through OpenImageIO, which official Blender builds bundle (Blender's own UV-layout exporter uses
it the same way: scripts/addons_core/io_mesh_uv_layout/export_uv_png.py); the OpenEXR bindings'
API is AcademySoftwareFoundation/openexr's src/wrappers/python/README.md. One channel "Y", ZIP compression,
custom header attributes (str, int, float; EXR stores float attributes as 32-bit floats, so pass a
str for more than 7 significant digits). Files are written atomically (temp name + rename).
"""
from __future__ import annotations

import numpy as np

from ..core.errors import SolverError
from .meshio import read_bytes
from .output import atomic_write

BACKENDS = ("openexr", "oiio")
# Standard EXR header attributes that custom attributes must not overwrite.
RESERVED = {"channels", "compression", "dataWindow", "displayWindow", "lineOrder", "pixelAspectRatio",
            "screenWindowCenter", "screenWindowWidth", "type", "tiles", "name", "version", "chunkCount"}


def _openexr():
    try:
        import OpenEXR
        return OpenEXR
    except ImportError:
        return None


def _oiio():
    try:
        import OpenImageIO
        return OpenImageIO
    except ImportError:
        return None


def available_backends() -> list[str]:
    """The EXR backends importable here, in the order write_exr tries them."""
    return [name for name, mod in (("openexr", _openexr()), ("oiio", _oiio())) if mod is not None]


def _pick(backend):
    if backend is not None and backend not in BACKENDS:
        raise SolverError(f"unknown EXR backend {backend!r}; choose one of {', '.join(BACKENDS)}")
    names = available_backends() if backend is None else [backend]
    for name in names:
        mod = _openexr() if name == "openexr" else _oiio()
        if mod is not None:
            return name, mod
    raise SolverError("cannot write EXR: neither the OpenEXR module (pip install openexr) nor "
                      "OpenImageIO (bundled with Blender) is available"
                      if backend is None else f"cannot use EXR backend {backend!r}: module not installed")


def _check_attributes(attributes) -> dict:
    out = {}
    for key, val in (attributes or {}).items():
        if not isinstance(key, str) or not key:
            raise SolverError(f"EXR attribute names must be non-empty strings, got {key!r}")
        if key in RESERVED:
            raise SolverError(f"EXR attribute {key!r} is a standard header field and cannot be set")
        if isinstance(val, (bool, np.bool_)):
            val = int(val)
        elif isinstance(val, np.integer):
            val = int(val)
        elif isinstance(val, np.floating):
            val = float(val)
        if not isinstance(val, (str, int, float)):
            raise SolverError(f"EXR attribute {key!r} must be a str, int or float, got {type(val).__name__}")
        out[key] = val
    return out


def write_exr(path, image, attributes=None, *, backend: str | None = None) -> None:
    """Write a 2-D image (H, W) as a float32 single-channel ("Y") ZIP-compressed EXR with custom
    header attributes {name: str | int | float}. Row 0 of `image` is the top of the picture.
    backend: None (OpenEXR, else OpenImageIO), "openexr" or "oiio"."""
    img = np.asarray(image)
    if img.ndim != 2 or img.shape[0] < 1 or img.shape[1] < 1:
        raise SolverError(f"EXR image must be a non-empty 2-D array (H, W), got shape {img.shape}")
    if not np.issubdtype(img.dtype, np.number):
        raise SolverError(f"EXR image must be numeric, got {img.dtype}")
    img = np.ascontiguousarray(img, dtype=np.float32)
    attrs = _check_attributes(attributes)
    name, mod = _pick(backend)
    with atomic_write(path) as tmp:
        try:
            if name == "openexr":
                header = {"compression": mod.ZIP_COMPRESSION, "type": mod.scanlineimage, **attrs}
                with mod.File(header, {"Y": img}) as f:
                    f.write(tmp)
            else:
                _write_oiio(mod, tmp, img, attrs)
        except SolverError:
            raise
        except Exception as exc:  # the bindings raise assorted types
            raise SolverError(f"{path}: cannot write EXR ({exc})") from None


def _write_oiio(oiio, tmp, img, attrs):
    h, w = img.shape
    spec = oiio.ImageSpec(w, h, 1, "float")
    spec.channelnames = ("Y",)
    spec.attribute("compression", "zip")
    for key, val in attrs.items():
        spec.attribute(key, val)
    out = oiio.ImageOutput.create(tmp)
    if out is None or not out.open(tmp, spec):
        raise SolverError(f"cannot write EXR: {oiio.geterror()}")
    # OIIO needs a 3-D (H, W, C) array: a 2-D one was silently scrambled (checked with OIIO 3.0.9
    # of the bpy 5.0.1 wheel)
    ok = out.write_image(np.ascontiguousarray(img[:, :, None]))
    out.close()
    if not ok:
        raise SolverError(f"cannot write EXR: {oiio.geterror()}")


def _plain(value):
    """Header values as plain Python: enums by name, arrays and tuples as lists."""
    if isinstance(value, (str, int, float)) and not isinstance(value, bool):
        return value
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, (tuple, list)):
        return [_plain(v) for v in value]
    if hasattr(value, "name") and isinstance(getattr(value, "name"), str):
        return value.name
    return str(value)


def read_exr(path, *, backend: str | None = None) -> tuple[np.ndarray, dict]:
    """Read a single-channel EXR: (image (H, W) float32, row 0 = top; header dict). The header holds
    the custom attributes as str / int / float, and 'compression' as a lower-case name ("zip").
    A file whose only channel is not called "Y" is read too; several channels without "Y" fail."""
    read_bytes(path)  # clear errors for missing, folder, empty
    name, mod = _pick(backend)
    try:
        if name == "openexr":
            with mod.File(str(path)) as f:
                header = {k: _plain(v) for k, v in f.header().items()}
                channels = f.channels()
                names = list(channels)
                key = "Y" if "Y" in channels else (names[0] if len(names) == 1 else None)
                if key is None:
                    raise SolverError(f"{path}: no 'Y' channel (channels: {', '.join(names)})")
                img = np.asarray(channels[key].pixels)
            comp = str(header.get("compression", ""))
            header["compression"] = comp.lower().replace("_compression", "")
        else:
            inp = mod.ImageInput.open(str(path))
            if inp is None:
                raise SolverError(f"{path}: cannot read EXR: {mod.geterror()}")
            spec = inp.spec()
            img = inp.read_image(format="float")
            inp.close()
            names = list(spec.channelnames)
            if "Y" in names:
                img = img[:, :, names.index("Y")]
            elif len(names) == 1:
                img = img[:, :, 0]
            else:
                raise SolverError(f"{path}: no 'Y' channel (channels: {', '.join(names)})")
            header = {a.name: _plain(a.value) for a in spec.extra_attribs}
            header["compression"] = str(header.get("compression", "")).lower()
    except SolverError:
        raise
    except Exception as exc:
        raise SolverError(f"{path}: cannot read EXR ({exc})") from None
    if img.ndim != 2:
        raise SolverError(f"{path}: expected one channel, got an image of shape {img.shape}")
    return np.ascontiguousarray(img, dtype=np.float32), header
