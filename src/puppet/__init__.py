"""puppet: physical puppeteering of 3D characters by spatial keyframing.

A handle position in 3D space is turned into a character pose by radial basis
function interpolation of key poses attached to positions (spatial keyframing).
Units are metres; the world is right-handed and Y-up.
"""

from typing import TYPE_CHECKING

from .errors import FileFormatError, PuppetError

if TYPE_CHECKING:
    from .engine.rig import Rig
    from .engine.skeleton import Part, Pose, Skeleton

__version__ = "0.1.0"

__all__ = ["FileFormatError", "Part", "Pose", "PuppetError", "Rig", "Skeleton", "__version__"]

# Imported on first use: the skeleton pulls in numpy, Rig the JIT kernels (numba), so
# `puppet --help` and `import puppet.errors` stay fast. The README's names
# puppet.characters and puppet.rotation live in the engine.
_LAZY = {"Part": ".engine.skeleton", "Pose": ".engine.skeleton", "Skeleton": ".engine.skeleton",
         "Rig": ".engine.rig", "characters": ".engine.characters", "rotation": ".engine.rotation", "rigs": ".rigs"}


def __getattr__(name):
    where = _LAZY.get(name)
    if where is None:
        raise AttributeError(f"module 'puppet' has no attribute {name!r}")
    import importlib

    module = importlib.import_module(where, __name__)
    return module if name in ("characters", "rotation", "rigs") else getattr(module, name)
