"""The Blender side of hemilux: everything that imports bpy lives in this package.

Blender objects -> arrays (scene_io) -> the solver (../solver, pure numpy) -> attributes, images and
files (results). Registered in order: properties, operators, panel, the `hemilux` command line.
"""
from . import cli, ops, props, ui

_MODULES = (props, ops, ui, cli)


def register():
    for m in _MODULES:
        m.register()


def unregister():
    for m in reversed(_MODULES):
        m.unregister()
