"""Reports: what a person reads: tables, plots and mask images of the results.

The submodules load on first use (``sunshade.report.tables`` ...), so that a
command can name them at its top and import only the one a run needs:
``solve --json`` writes no table, plot or mask and imports none of them.
"""

import importlib

#: The submodules, imported on first attribute access.
_SUBMODULES = frozenset({"format", "masks", "pick", "plots", "preview", "skyplot", "tables"})


def __getattr__(name):
    if name in _SUBMODULES:
        return importlib.import_module(f"{__name__}.{name}")
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
