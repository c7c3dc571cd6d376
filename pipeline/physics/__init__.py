"""Physics: closed forms and models, pure functions over numbers and arrays.

Radiometry (the lab's closed forms and Levoy's Ω), numerical integration on
the sphere, the solar position (NREL SPA via pvlib), the CIE general skies
and tilted surfaces, sky grids, the colours of the light and tone curves.
Nothing here reads a file or knows about settings or the command line;
functions take values with their units in their names and raise
``ValueError``/``TypeError``.
"""

import importlib

#: Submodules imported on first attribute access (``physics.skymodel.X``): the app names them at
#: its top, and a run in the seed's world (horizontal, uniform sky: every ROI solve with a zenith)
#: never loads the CIE skies and the sphere's quadrature (≈4 ms of start-up).
_SUBMODULES = frozenset({"skymodel"})


def __getattr__(name):
    if name in _SUBMODULES:
        return importlib.import_module(f"{__name__}.{name}")
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
