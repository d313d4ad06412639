"""hemilux as a Blender extension: this folder is the extension root (blender_manifest.toml).

This file must import without bpy: pytest imports it while collecting the solver tests, so the
add-on (everything that needs bpy lives in addon/) is imported only when Blender registers it.
"""


def register():
    from .addon import register as _register

    _register()


def unregister():
    from .addon import unregister as _unregister

    _unregister()
