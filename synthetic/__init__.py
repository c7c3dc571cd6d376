"""Synthetic scenes with a known answer, a RAW camera model and file writers.

A Lambertian, textured ground lit by a sun of solid angle :math:`\\Omega`
and a uniform sky, rendered through a linear Bayer camera that uses a real
camera's DNG colour matrix, and written as DNG / OpenEXR / TIFF / JPEG with
a ``truth.json`` sidecar that holds the answer (:math:`k`, :math:`\\Omega`,
and what a green-channel method would measure instead).

Submodules
----------
:mod:`sunshade.synthetic.camera`
    ``CameraModel``, ``CAMERAS`` presets, ``DEFAULT_EXPOSURE`` (exposures are
    :class:`sunshade.image.exposure.Exposure`, the pipeline's own).
:mod:`sunshade.synthetic.scene`
    ``SceneParams``, ``render_pair``, ``render_single``.
:mod:`sunshade.synthetic.writers`
    ``write_dng``, ``write_exr``, ``write_tiff``, ``write_jpeg``.
:mod:`sunshade.synthetic.make`
    ``make_pair``, ``make_single``: files plus ``truth.json``.
:mod:`sunshade.synthetic.ibl`, :mod:`sunshade.synthetic.realsky`
    Scenes lit by a real panorama, and under a real (CIE) sky.
:mod:`sunshade.synthetic.skybracket`, :mod:`sunshade.synthetic.skyday`
    Fisheye RAW sky brackets, and a day: a bracket and a shadow pair under the same sky.

The command ``sunshade synth`` is :mod:`sunshade.cli.synth`.

Importing this package is cheap: the heavy modules load on first use, so
``sunshade --help`` does not pay for numpy, OpenImageIO or colour-science.

Examples
--------
>>> import tempfile
>>> from sunshade import synthetic
>>> truth = synthetic.make_pair(tempfile.mkdtemp(), seed=1, size=(64, 48))
>>> round(truth["ratio_lit_shadow"], 3)
7.488
"""

from __future__ import annotations

import importlib

if __name__ != "sunshade.synthetic":  # the folder is synthetic/, the package sunshade.synthetic
    raise ImportError(f"import sunshade.synthetic, not {__name__} (see pyproject.toml)")

__all__ = ["make_pair", "make_single", "camera", "scene", "writers", "make"]

_LAZY = {"make_pair": ("sunshade.synthetic.make", "make_pair"),
         "make_single": ("sunshade.synthetic.make", "make_single")}
_SUBMODULES = {"camera", "scene", "writers", "make", "ibl", "realsky", "skybracket", "skyday"}


def __getattr__(name):
    if name in _LAZY:
        module, attr = _LAZY[name]
        return getattr(importlib.import_module(module), attr)
    if name in _SUBMODULES:
        return importlib.import_module(f"sunshade.synthetic.{name}")
    raise AttributeError(f"module 'sunshade.synthetic' has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(__all__))
