"""Bytes in and out, no physics: meshio.py (OBJ, PLY, points and result CSV, atomic writes),
exr.py (float images), lightmap.py (values baked into UV space)."""
