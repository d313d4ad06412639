"""Bytes in and out, no physics: meshio.py (the mesh reader every command uses, picking OBJ, PLY,
STL or 3DS by suffix; points and result CSV; atomic writes), stl.py (binary and ASCII STL),
tds.py (3D Studio .3ds), exr.py (float images), lightmap.py (values baked into UV space)."""
