"""The Python entry points: what ``import sunshade`` offers a notebook.

Each takes keyword arguments named with their units (``sun_zenith_deg=30``,
``rotate_deg=90``), checked exactly as the command line checks its flags, and
returns a typed result with ``to_dict()`` (the same object ``--json``
prints). The command line calls the same functions of :mod:`sunshade.app`.

Examples
--------
>>> import sunshade
>>> sunshade.radiometry.sun_solid_angle(300_000.0, 5.0)  # Levoy's Ω for k = 5  # doctest: +ELLIPSIS
4.18879...e-05
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping

from sunshade.app.config import Settings, load_config, settings_from_keywords
from sunshade.app.falloff import FalloffRequest
from sunshade.app.lab import LabRow, evaluate, run_table
from sunshade.app.result import Solution, read_truth
from sunshade.app.sky import SkyMeasurement, measure_panorama
from sunshade.app.skyraw import BracketRequest, measure_bracket
from sunshade.app.solve import solve
from sunshade.cli.sky import check_bracket_tables

__all__ = ["solve_pair", "solve_frame", "measure_sky", "measure_sky_bracket", "lab", "settings"]


def settings(*, config: str | Path | None = None, **keywords: Any) -> Settings:
    """The :class:`~sunshade.app.config.Settings` a solve runs with.

    Parameters
    ----------
    config
        A TOML settings file (``configs/``); keywords win over it [path].
    **keywords
        Settings by field name, units in the name: ``sun_zenith_deg`` [°],
        ``sun_sky_ratio`` [1], ``sky_view_factor`` [1], ``lit_roi`` /
        ``shadow_roi`` (X, Y, W, H) [px], ``exposure_time_s`` [s], ``bootstrap``
        [1] … (every field of :class:`~sunshade.app.config.Settings`).

    Raises
    ------
    TypeError
        An unknown keyword (with the closest valid one).
    sunshade.errors.UsageError, sunshade.errors.ConfigError
        A value out of range, or a bad config file.
    """
    return settings_from_keywords(keywords, config=load_config(config) if config is not None else None)


def solve_pair(lit_path: str | Path, shadow_path: str | Path, *, config: str | Path | None = None,
               truth: Mapping | str | Path | None = None, **keywords: Any) -> Solution:
    """The sun's solid angle from the same surface photographed in sun and in shadow.

    Parameters
    ----------
    lit_path, shadow_path
        The two photos: RAW (DNG, CR2, NEF …), scene-linear (EXR, HDR,
        TIFF) or display-referred (JPEG, PNG) [path].
    config
        A TOML settings file; keywords win over it [path].
    truth
        A synthetic scene's ``truth.json`` (path or dict) to compare with [-].
    **keywords
        Settings, named as :class:`~sunshade.app.config.Settings` fields with
        their units: ``sun_zenith_deg=30``, ``lit_roi=(x, y, w, h)`` [px],
        ``auto_regions=True`` …

    Returns
    -------
    Solution
        ``.sun`` (k, Ω and their intervals), ``.lit``/``.shadow`` (what was
        measured), ``.warnings``; ``.to_dict()`` is ``solve --json``'s object.

    Raises
    ------
    sunshade.errors.SunshadeError
        Any problem with the input, in one line naming the file and what to do.

    Examples
    --------
    >>> import sunshade, tempfile  # doctest: +SKIP
    >>> d = tempfile.mkdtemp(); _ = sunshade.synthetic.make_pair(d, seed=1)  # doctest: +SKIP
    >>> r = sunshade.solve_pair(f"{d}/lit.dng", f"{d}/shadow.dng")  # doctest: +SKIP
    >>> r.sun.sun_solid_angle_sr  # doctest: +SKIP
    6.79...e-05
    """
    st = settings(config=config, **keywords)
    return solve(lit_path, shadow_path, st, truth=truth if truth is None or isinstance(truth, Mapping) else read_truth(truth))


def solve_frame(path: str | Path, *, config: str | Path | None = None,
                truth: Mapping | str | Path | None = None, **keywords: Any) -> Solution:
    """The sun's solid angle from one photo of sunlit ground with a shadow on it.

    With ``lit_roi`` and ``shadow_roi`` (X, Y, W, H) [px] the two regions are
    measured as given; without them the regions are found automatically
    (docs/segmentation.md) or the photo is refused with a
    :class:`~sunshade.errors.RegionError` saying why.

    Parameters, returns and errors as :func:`solve_pair`.
    """
    st = settings(config=config, **keywords)
    return solve(path, None, st, truth=truth if truth is None or isinstance(truth, Mapping) else read_truth(truth))


def measure_sky(path: str | Path, *, projection: str = "latlong", fov_deg: float = 180.0,
                rotate_deg: float = 0.0, up: str | None = None, colourspace: str = "sRGB",
                threshold: float = 1000.0, max_sun_radius_deg: float = 5.0,
                measured_illuminance_lx: float | None = None,
                max_megapixels: float = 400.0, colour: bool = False) -> SkyMeasurement:
    """The sun and the sky of a calibrated HDR panorama: E_sun, E_sky and ρ = L_sun/L_sky.

    Parameters
    ----------
    path
        A latitude-longitude HDR/EXR, or a fisheye looking at the zenith [path].
    projection
        ``"latlong"``, ``"equidistant"``, ``"equisolid"`` or ``"stereographic"``.
    fov_deg
        Fisheye field of view [°].
    rotate_deg
        Compass bearing of the panorama's centre column (or the fisheye's top) [°].
    up
        ``"y"`` or ``"z"``: the frame of ``sun_direction_file``; None reads the file's.
    colourspace
        RGB primaries of the file (sRGB/BT.709 unless named) [-].
    threshold
        The sun is brighter than this many times the sky's median [1], > 1.
    max_sun_radius_deg
        The largest sun region accepted [°], > 0.
    measured_illuminance_lx
        A measured horizontal illuminance that fills a clipped sun's disc [lx].
    max_megapixels
        Refuse larger files [MP].
    colour
        Also report the sun's and the sky's chromaticity and CCT (``.colours``) [-].

    Returns
    -------
    SkyMeasurement
        ``.to_dict()`` is ``sky --json``'s object.
    """
    return measure_panorama(path, projection=projection, fov_deg=fov_deg, up=up, rotate_deg=rotate_deg,
                            colourspace=colourspace, threshold=threshold,
                            max_sun_radius_deg=max_sun_radius_deg,
                            measured_illuminance=measured_illuminance_lx, max_megapixels=max_megapixels,
                            colour=colour)


def measure_sky_bracket(paths, *, projection: str = "equisolid", fov_deg: float = 180.0,
                        circle_px: tuple[float, float, float] | None = None, rotate_deg: float = 0.0,
                        camera_tilt_deg: float = 0.0, camera_azimuth_deg: float = 0.0,
                        nd_stops: Mapping[str, float] | None = None,
                        exposure_time_s: Mapping[str, float] | None = None, threshold: float = 1000.0,
                        max_sun_radius_deg: float = 5.0, lens_spread_deg: float = 1.0,
                        measured_illuminance_lx: float | None = None, flat: str | Path | None = None,
                        lens_profile: str | None = None, gainmap: bool = True, colour: bool = False,
                        max_megapixels: float = 400.0) -> SkyMeasurement:
    """The sun and the sky from your own camera's RAW bracket (or one RAW frame), merged per CFA site.

    ``sunshade sky F0.dng F1.dng … --projection P --fov DEG`` from Python:
    the same request and the same result.

    Parameters
    ----------
    paths
        The RAW frames of one bracket [paths], one or more.
    projection
        The lens: ``"equisolid"``, ``"equidistant"``, ``"stereographic"`` or ``"rectilinear"``.
    fov_deg
        Field of view across the image circle [°].
    circle_px
        The image circle (cx, cy, r) in viewer pixels [px]; None: detected.
    rotate_deg
        Compass bearing of the top of the level frame [°].
    camera_tilt_deg, camera_azimuth_deg
        The optical axis's angle from the zenith and the azimuth it tilts toward [°].
    nd_stops
        {frame (path or file name): ND filter} [EV].
    exposure_time_s
        {frame: exposure time} replacing the EXIF one [s].
    threshold, max_sun_radius_deg, lens_spread_deg
        As :func:`measure_sky` [1], [°], [°].
    measured_illuminance_lx
        A horizontal illuminance that fills a sun clipped in every frame [lx].
    flat, lens_profile, gainmap
        The falloff correction: a flat-field frame [path], lensfun's profile
        (``"auto"`` or a name), and whether to apply the DNG's GainMap [-].
    colour
        Also report the sun's and the sky's chromaticity and CCT [-].
    max_megapixels
        Refuse larger frames [MP].

    Returns
    -------
    SkyMeasurement
        ``.to_dict()`` is ``sky --json``'s object (with the per-frame statistics);
        ``.sun_sky_luminance_ratio_equivalent`` is the ρ to give :func:`solve_pair`
        as ``sun_sky_ratio`` (README, "The closed loop").
    """
    files = [str(p) for p in ([paths] if isinstance(paths, (str, Path)) else paths)]
    nd = {str(k): float(v) for k, v in (nd_stops or {}).items()}
    ex = {str(k): float(v) for k, v in (exposure_time_s or {}).items()}
    check_bracket_tables(files, nd, ex, flat=flat, lens_profile=lens_profile)
    req = BracketRequest(
        projection=projection, fov_deg=fov_deg, circle=None if circle_px is None else tuple(circle_px),
        rotate_deg=rotate_deg, camera_tilt_deg=camera_tilt_deg, camera_azimuth_deg=camera_azimuth_deg,
        nd_stops=nd, exposure_time_s=ex, threshold=threshold, max_sun_radius_deg=max_sun_radius_deg,
        lens_spread_deg=lens_spread_deg, measured_illuminance=measured_illuminance_lx,
        falloff=FalloffRequest(gainmap=gainmap, flat=None if flat is None else str(flat),
                               lens_profile=lens_profile, max_megapixels=max_megapixels),
        max_megapixels=max_megapixels, colour=colour)
    return measure_bracket(files, req)


def lab(exercise: str | None = None, **params: Any) -> list[LabRow] | LabRow:
    """The radiometry lab: each exercise's closed form beside quadrature and quasi-Monte Carlo.

    Parameters
    ----------
    exercise
        One exercise (a :mod:`sunshade.radiometry` function name, e.g.
        ``"spherical_cap_area"``); None evaluates the whole table.
    **params
        The exercise's parameters, in its function's units (only with ``exercise``).

    Returns
    -------
    LabRow or list of LabRow
        ``.closed_form``, ``.numerical``, ``.rel_error``, ``.agrees`` …; ``.to_dict()``.
    """
    if exercise is None:
        if params:
            raise TypeError("lab() takes parameters only with an exercise, e.g. "
                            "lab('spherical_cap_area', theta0=0.3)")
        return run_table()
    return evaluate(exercise, params or None)
