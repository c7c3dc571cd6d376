"""sunshade: the sun's solid angle from how dark a shadow is.

The package is split into one module per stage (``decode``, ``exposure``,
``luminance``, ``regions``, ``radiometry``, ``sun``, ``report``, ``cli``);
importing :mod:`pipeline` itself stays cheap (no rawpy, OpenImageIO,
colour-science or scikit-image) so that ``sunshade --help`` starts fast.
"""

__all__ = ["__version__"]

__version__ = "0.1.0"
