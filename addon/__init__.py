"""QuadRig: soft-tissue-aware rigs from optical motion capture.

The bpy-facing layer only: it reads marker empties, calls the quadrig core
(a Rust module shipped as a wheel with this extension) and writes Blender
data. All math lives in the core. Nothing runs at import time.
"""

from . import (  # noqa: F401  (modules for scripts and tests: bl_ext.user_default.quadrig.*)
    anim,
    bind_ops,
    binding,
    fitting,
    importer,
    markers,
    operators,
    panel,
    preview,
    props,
    rigwriter,
    segments,
    standin,
)

_modules = (props, operators, bind_ops, importer, panel)


def register():
    for m in _modules:
        m.register()


def unregister():
    for m in reversed(_modules):
        m.unregister()
