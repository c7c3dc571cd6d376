"""sunshade: the sun's solid angle from how dark a shadow is.

Importing :mod:`sunshade` stays cheap (no rawpy, OpenImageIO, colour-science
or matplotlib) so that ``sunshade --help`` starts fast.
"""

if __name__ != "sunshade":  # the folder is pipeline/, the package sunshade (pyproject.toml)
    raise ImportError(f"import sunshade, not {__name__} (see pyproject.toml)")

from sunshade._version import __version__  # noqa: E402

__all__ = ["__version__"]
