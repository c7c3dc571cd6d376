"""sunshade: the sun's solid angle from how dark a shadow is, and the radiometry around it.

From Python::

    import sunshade

    r = sunshade.solve_pair("lit.dng", "shadow.dng", sun_zenith_deg=30)
    r.sun.sun_solid_angle_sr, r.sun.sun_solid_angle_ci_sr   # Ω and its 95 % interval [sr]
    r.to_dict()                                              # what `sunshade solve --json` prints

    frame = sunshade.solve_frame("shadow-on-ground.dng", sun_zenith_deg=30)  # automatic regions
    sky = sunshade.measure_sky("sky.exr")                    # E_sun, E_sky, rho from a panorama
    raw = sunshade.measure_sky_bracket(["s0.dng", "s1.dng"], fov_deg=180)  # ... from a RAW bracket
    sunshade.lab("spherical_cap_area", theta0=0.3)           # closed form vs numerical
    sunshade.radiometry.sun_solid_angle(300_000, 5.0)         # the lab's closed forms

Entry points (:mod:`sunshade.api`): :func:`solve_pair`, :func:`solve_frame`,
:func:`measure_sky`, :func:`measure_sky_bracket`, :func:`lab`, :func:`settings`; their keyword arguments
carry their units in their names, and each result has ``to_dict()``.
Submodules: :mod:`sunshade.radiometry` (the closed forms), :mod:`sunshade.errors`
(the exceptions), :mod:`sunshade.synthetic` (scenes with known answers).
The layers below are mapped in ``docs/architecture.md``.

Importing :mod:`sunshade` is cheap: the entry points load on first use, so
``sunshade --help`` and ``import sunshade`` import no numpy, rawpy,
OpenImageIO or colour-science.
"""

if __name__ != "sunshade":  # the folder is pipeline/, the package sunshade (pyproject.toml)
    raise ImportError(f"import sunshade, not {__name__} (see pyproject.toml)")

import importlib

from sunshade._version import __version__

__all__ = [
    "__version__",
    "solve_pair",
    "solve_frame",
    "measure_sky",
    "measure_sky_bracket",
    "lab",
    "settings",
    "radiometry",
    "errors",
    "synthetic",
]

#: Name → (module, attribute or None for the module itself), imported on first use.
_LAZY = {
    "solve_pair": ("sunshade.api", "solve_pair"),
    "solve_frame": ("sunshade.api", "solve_frame"),
    "measure_sky": ("sunshade.api", "measure_sky"),
    "measure_sky_bracket": ("sunshade.api", "measure_sky_bracket"),
    "lab": ("sunshade.api", "lab"),
    "settings": ("sunshade.api", "settings"),
    "radiometry": ("sunshade.physics.radiometry", None),
    "errors": ("sunshade.errors", None),
    "synthetic": ("sunshade.synthetic", None),
}


def __getattr__(name):
    try:
        module, attr = _LAZY[name]
    except KeyError:
        raise AttributeError(f"module 'sunshade' has no attribute {name!r}") from None
    value = importlib.import_module(module)
    return value if attr is None else getattr(value, attr)


def __dir__():
    return sorted(set(globals()) | set(__all__))
