"""Settings for ``solve`` (and the commands that reuse it), layered as
defaults → TOML config file → command-line flags.

A config file may hold the keys at top level or under a ``[solve]`` table;
keys use underscores or hyphens.  Unknown keys, wrong types and out-of-range
values are a :class:`~sunshade.errors.ConfigError` naming the key (and the
closest valid key for a typo).

The fields of :class:`Settings` carry their units (``sun_zenith_deg``,
``exposure_time_s``); the config keys, manifest columns and flags keep the
names users have always written (``sun_zenith = 30``, ``--sun-zenith 30``).
:data:`SETTING_KEYS` is the one table between the two; the field names are
accepted as keys too.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

from sunshade.app.sunpos import parse_location, parse_time, parse_utc_offset
from sunshade.errors import ConfigError, UsageError, one_line, quote
from sunshade.physics.catalog import parse_sky, parse_tone_spec

__all__ = [
    "EXPOSURE_RANGES",
    "settings_from_keywords",
    "Settings",
    "SETTING_KEYS",
    "setting_field",
    "setting_key",
    "setting_flag",
    "SETTING_HELP",
    "parse_roi",
    "load_config",
    "validate_mapping",
    "merge_settings",
]


@dataclass(frozen=True)
class Settings:
    """Every option of ``solve``; field docs double as ``--help`` text."""

    lit_roi: tuple[int, int, int, int] | None = None
    shadow_roi: tuple[int, int, int, int] | None = None
    sun_sky_ratio: float = 300_000.0
    sun_sky_ratio_sigma: float = 0.0
    sun_zenith_deg: float = 0.0
    sky_view_factor: float = 1.0
    exposure_time_s: float | None = None
    f_number: float | None = None
    iso: float | None = None
    lit_exposure_time_s: float | None = None
    lit_f_number: float | None = None
    lit_iso: float | None = None
    shadow_exposure_time_s: float | None = None
    shadow_f_number: float | None = None
    shadow_iso: float | None = None
    colourspace: str = "sRGB"
    clip_threshold: float = 0.98
    max_clipped_fraction: float = 0.02
    bootstrap: int = 2000
    confidence: float = 0.95
    seed: int = 0
    max_megapixels: float = 400.0
    # Automatic regions in one photo (pipeline/segment.py, docs/segmentation.md).
    segment_scale: int | None = None
    penumbra_margin_px: float | None = None
    band_width_px: float = 16.0
    auto_regions: bool = False
    # The real sky (pipeline/solar.py, skymodel.py, colours.py, tone.py; docs/physics.md).
    sun_azimuth_deg: float | None = None
    time: str | None = None
    utc_offset: str | None = None
    location: str | None = None
    surface_tilt_deg: float = 0.0
    surface_azimuth_deg: float = 180.0
    ground_albedo: float = 0.2
    sky: str = "uniform"
    sun_solid_angle_sr: float | None = None
    true_sun: bool = False
    colour: bool = False
    tone_curve: str | None = None
    response: str | None = None
    # Orientation and lens falloff (docs/physics.md "Orientation, lens falloff and linear DNG").
    roi_coords: str = "viewer"
    gainmap: bool = True
    flat: str | None = None
    lens_profile: str | None = None
    # Partial reads of the ROIs (docs/performance.md "Partial reads").
    full_decode: bool = False
    #: (field, "config" | "flag") for every setting that was given, so that
    #: e.g. a --sun-zenith flag can win over the photo's EXIF time and place.
    provenance: tuple[tuple[str, str], ...] = field(default=(), compare=False, repr=False,
                                                    metadata={"internal": True})

    def exposure_overrides(self, which: str) -> dict[str, float]:
        """The exposure values the flags and config give one image.

        Per-image settings win over the shared ones (``lit_iso`` over ``iso``).

        Parameters
        ----------
        which
            ``"lit"`` or ``"shadow"`` [text].

        Returns
        -------
        dict
            :class:`sunshade.image.exposure.Exposure` field name → value [s, 1, 1],
            for :func:`sunshade.image.exposure.apply_overrides`.
        """
        out = {}
        # The settings are named like the Exposure fields (exposure_time_s, f_number, iso).
        for name in _EXPOSURE_FIELDS:
            value = getattr(self, f"{which}_{name}")
            if value is None:
                value = getattr(self, name)
            if value is not None:
                out[name] = value
        return out


_EXPOSURE_FIELDS = ("exposure_time_s", "f_number", "iso")


#: Config key (also manifest column, and flag without its ``--``) → :class:`Settings`
#: field, for the fields whose name carries a unit; every other key is its
#: field's name.  The field names are accepted as keys as well.
SETTING_KEYS = {
    "sun_zenith": "sun_zenith_deg",
    "sun_azimuth": "sun_azimuth_deg",
    "surface_tilt": "surface_tilt_deg",
    "surface_azimuth": "surface_azimuth_deg",
    "sun_solid_angle": "sun_solid_angle_sr",
    "exposure_time": "exposure_time_s",
    "lit_exposure_time": "lit_exposure_time_s",
    "shadow_exposure_time": "shadow_exposure_time_s",
    "penumbra_margin": "penumbra_margin_px",
    "band_width": "band_width_px",
}
_FIELD_KEYS = {f: k for k, f in SETTING_KEYS.items()}
_FIELDS = {f.name: f for f in fields(Settings) if not f.metadata.get("internal")}


def setting_field(key: str) -> str | None:
    """The :class:`Settings` field a config key, manifest column or flag name sets.

    Parameters
    ----------
    key
        ``"sun_zenith"``, ``"sun-zenith"`` or the field's own name
        ``"sun_zenith_deg"`` [text].

    Returns
    -------
    str or None
        The field's name, or None when no setting has that key.

    Examples
    --------
    >>> setting_field("sun-zenith"), setting_field("sun_zenith_deg"), setting_field("sun_zenit")
    ('sun_zenith_deg', 'sun_zenith_deg', None)
    """
    name = str(key).replace("-", "_")
    name = SETTING_KEYS.get(name, name)
    return name if name in _FIELDS else None


def setting_key(field_name: str) -> str:
    """The key users write for a :class:`Settings` field (config files, manifests).

    Examples
    --------
    >>> setting_key("sun_zenith_deg"), setting_key("bootstrap")
    ('sun_zenith', 'bootstrap')
    """
    return _FIELD_KEYS.get(field_name, field_name)


def setting_flag(field_name: str) -> str:
    """The command-line flag of a :class:`Settings` field.

    Examples
    --------
    >>> setting_flag("exposure_time_s")
    '--exposure-time'
    """
    return "--" + setting_key(field_name).replace("_", "-")


SETTING_HELP = {
    "lit_roi": "lit region X,Y,W,H [px]",
    "shadow_roi": "shadow region X,Y,W,H [px]",
    "sun_sky_ratio": "sun/sky luminance ratio rho = L_sun/L_sky [1] (default 300000)",
    "sun_sky_ratio_sigma": "relative 1-sigma uncertainty of rho [1], e.g. 0.2",
    "sun_zenith_deg": "solar zenith angle [deg] (default 0: sun overhead)",
    "sky_view_factor": "fraction of the sky the shadowed point sees, in (0, 1] (default 1)",
    "exposure_time_s": "exposure time [s] for both images (overrides metadata)",
    "f_number": "f-number N for both images (overrides metadata)",
    "iso": "ISO speed for both images (overrides metadata)",
    "colourspace": "RGB colourspace of linear RGB input (default sRGB; e.g. ACEScg, ITU-R BT.2020)",
    "clip_threshold": "fraction of the white level above which a raw value counts as clipped (default 0.98)",
    "max_clipped_fraction": "fail when more than this fraction of a region is clipped (default 0.02)",
    "bootstrap": "bootstrap resamples for the 95%% interval (default 2000; 0: none, else at least 20)",
    "confidence": "confidence level of the interval (default 0.95)",
    "seed": "random seed of the bootstrap (default 0)",
    "max_megapixels": "refuse frames whose declared size exceeds this [MP] (default 400)",
    "segment_scale": "automatic regions: segment on N x N bins of the sample grid (2x2 CFA "
                     "superpixel for RAW) [samples] (default: the coarsest of 1, 2, 4, 8 keeping >= 300000 cells, "
                     "e.g. 4 for 24 MP); masks are applied at full resolution",
    "penumbra_margin_px": "automatic regions: measure only samples at least this far from the shadow "
                          "edge [px] (default: the measured 10-90%% penumbra width / 0.69 + 2 cells)",
    "band_width_px": "automatic regions: depth of the paired lit and shadow bands beyond the margin "
                     "[px] (default 16)",
    "auto_regions": "for a LIT SHADOW pair: find the measurable region inside each image "
                    "(lit class / shadow class, or the frame less border and hot spots)",
    "sun_azimuth_deg": "solar azimuth [deg] clockwise from north, with --sun-zenith (for a tilted "
                       "surface or a CIE sky)",
    "time": "capture time, ISO 8601 with a time zone (e.g. 2024-06-21T15:30+02:00); with "
            "--location gives the sun's position (pvlib)",
    "utc_offset": "UTC offset of a time stamp that has none (--time, or EXIF without OffsetTimeOriginal: "
                  "it beats the zone of the GPS position; GPS UTC stamps beat it), e.g. -07:00 or +2",
    "location": "capture place LAT,LON[,ALT] [deg, deg, m], north and east positive",
    "surface_tilt_deg": "tilt of the measured surface from horizontal [deg] (default 0)",
    "surface_azimuth_deg": "azimuth the surface faces [deg] clockwise from north (default 180: south)",
    "ground_albedo": "albedo of the ground a tilted surface sees [1] (default 0.2)",
    "sky": "sky luminance model: uniform (default), cie-1 ... cie-15, cie-clear, cie-overcast, "
           "cie-polluted, cie-turbid",
    "sun_solid_angle_sr": "inverse mode: the sun's solid angle [sr]; the photo then gives rho = "
                          "L_sun/L_sky",
    "true_sun": "inverse mode with the true sun's solid angle for the photo's date (annual mean "
                "if the date is unknown)",
    "colour": "report chromaticity and CCT of lit, shadow, sky-only and sun-only light "
              "(colour-science)",
    "tone_curve": "decoding of display-referred input: srgb (default), 'gamma N', linear, "
                  "filmic, response",
    "response": "measured camera response file (code value, linear value) for --tone-curve response",
    "roi_coords": "what --lit-roi/--shadow-roi are in: viewer (default: the photo as an image viewer "
                  "shows it, EXIF Orientation applied) or sensor (the stored pixel order)",
    "full_decode": "decode the whole RAW frame with LibRaw even when only the ROIs' strips or tiles "
                   "need reading (default false: a DNG with ROIs is read in part when that is exact)",
    "gainmap": "apply the DNG's GainMap lens-shading opcodes (default true; --no-gainmap to compare)",
    "flat": "flat-field frame (uniform diffuser or overcast sky, same lens, focal length, aperture and "
            "focus) whose normalised response corrects the lens falloff",
    "lens_profile": "correct the lens falloff with lensfun's profile: auto (EXIF LensModel) or the "
                    "lens's name",
}


#: The fewest bootstrap resamples that make a 95 % interval (0 turns the interval off).
MIN_BOOTSTRAP = 20

_RANGES = {
    "sun_sky_ratio": (0.0, math.inf, "open"),
    "sun_sky_ratio_sigma": (0.0, 10.0, "closed"),
    "sun_zenith_deg": (0.0, 90.0, "right-open"),
    "sky_view_factor": (0.0, 1.0, "left-open"),
    "clip_threshold": (0.0, 1.0, "left-open"),
    "max_clipped_fraction": (0.0, 1.0, "closed"),
    "bootstrap": (0, 1_000_000, "closed"),
    "seed": (0, math.inf, "right-open"),  # numpy's SeedSequence takes any integer >= 0
    "confidence": (0.0, 1.0, "open"),
    "max_megapixels": (0.0, math.inf, "open"),
    "segment_scale": (1, 256, "closed"),
    "penumbra_margin_px": (0.0, math.inf, "right-open"),
    "band_width_px": (0.0, math.inf, "open"),
    "sun_azimuth_deg": (0.0, 360.0, "right-open"),
    "surface_tilt_deg": (0.0, 180.0, "closed"),
    "surface_azimuth_deg": (0.0, 360.0, "right-open"),
    "ground_albedo": (0.0, 1.0, "closed"),
    "sun_solid_angle_sr": (0.0, 2 * math.pi, "open"),
}


def _realsky_validator(name):
    """Validation of the real-sky settings whose values are not plain numbers or strings."""

    def check(value, label, err):
        try:
            if name in ("true_sun", "colour"):
                if not isinstance(value, bool):
                    raise UsageError(f"{label} must be true or false, got {quote(value)}")
                return value
            if name == "utc_offset":
                parse_utc_offset(value)
                return value if isinstance(value, str) else f"{float(value):+g}"
            if not isinstance(value, str):
                raise UsageError(f"{label} must be a string, got {quote(value)}")
            if name == "location":
                parse_location(value)
            elif name == "time":
                parse_time(value, utc_offset=0, what=label)  # syntax only: the zone may come later
            elif name == "sky":
                parse_sky(value)
            elif name == "tone_curve":
                parse_tone_spec(value)
            return value
        except UsageError as exc:
            raise err(exc.message if exc.message.startswith(label) else f"{label}: {exc.message}") from None
        except ValueError as exc:
            raise err(f"{label}: {exc}") from None

    return check


_VALIDATORS = {n: _realsky_validator(n) for n in
               ("true_sun", "colour", "utc_offset", "location", "time", "sky", "tone_curve")}


def _check_bool(value, label, err):
    if not isinstance(value, bool):
        raise err(f"{label} must be true or false, got {quote(value)}")
    return value


_VALIDATORS["auto_regions"] = _check_bool
_VALIDATORS["gainmap"] = _check_bool
_VALIDATORS["full_decode"] = _check_bool


def _check_roi_coords(value, label, err):
    if value not in ("viewer", "sensor"):
        raise err(f"{label} must be viewer or sensor, got {value!r}")
    return value


_VALIDATORS["roi_coords"] = _check_roi_coords


# Wider than any camera, narrow enough that N²/(t·S) stays far inside a float:
# fuzzing found --shadow-iso 1e-300 overflowing to an infinite luminance.
_EXPOSURE_RANGES = {"exposure_time_s": (1e-9, 1e6, "closed"), "f_number": (0.1, 1e4, "closed"),
                    "iso": (1e-3, 1e9, "closed")}
_RANGES.update({prefix + name: bounds for name, bounds in _EXPOSURE_RANGES.items()
                for prefix in ("", "lit_", "shadow_")})
#: ``{"exposure_time_s" | "f_number" | "iso": (low, high, "closed")}``: the exposure every command takes.
EXPOSURE_RANGES = dict(_EXPOSURE_RANGES)


def parse_roi(text: Any, *, name: str = "roi") -> tuple[int, int, int, int]:
    """Parse ``"X,Y,W,H"`` (or a 4-sequence) into four ints [px]; W, H > 0."""
    if isinstance(text, str):
        parts = [p.strip() for p in text.replace(" ", ",").split(",") if p.strip()]
    elif isinstance(text, (list, tuple)):
        parts = list(text)
    else:
        raise UsageError(f"{name} must be X,Y,W,H in pixels, got {quote(text)}")
    try:
        values = tuple(int(str(p)) for p in parts)
    except ValueError:
        raise UsageError(f"{name} must be four integers X,Y,W,H in pixels, got {quote(text)}") from None
    if len(values) != 4:
        raise UsageError(f"{name} must be four integers X,Y,W,H in pixels, got {quote(text)}")
    x, y, w, h = values
    if x < 0 or y < 0:
        raise UsageError(f"{name} origin must be >= 0, got X={x}, Y={y}")
    if w <= 0 or h <= 0:
        raise UsageError(f"{name} must have a positive size, got W={w}, H={h}")
    return values


def _coerce(name: str, value: Any, *, label: str, err: type[UsageError]) -> Any:
    """``value`` checked and converted for the field ``name``; errors name ``label`` (the key or flag)."""
    typ = _FIELDS[name].type
    if name.endswith("_roi"):
        if value is None:
            return None
        try:
            return parse_roi(value, name=label)
        except UsageError as exc:
            raise err(exc.message) from None
    if name in _VALIDATORS and value is not None:
        return _VALIDATORS[name](value, label, err)
    if value is None:
        if "None" in str(typ):
            return None
        raise err(f"{label} must not be empty")
    if "str" in str(typ) and not isinstance(value, str):
        raise err(f"{label} must be a string, got {quote(value)}")
    if "int" in str(typ) and "float" not in str(typ):
        if isinstance(value, bool) or not isinstance(value, int):
            raise err(f"{label} must be an integer, got {quote(value)}")
    elif "float" in str(typ):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise err(f"{label} must be a number, got {quote(value)}")
        value = float(value)
        if not math.isfinite(value):
            raise err(f"{label} must be finite, got {quote(value)}")
    if name in _RANGES:
        _check_range(value, _RANGES[name], label, err)
    if name == "bootstrap" and 0 < value < MIN_BOOTSTRAP:
        # A 95 % percentile interval of 1 or 2 resamples is a point or a range of two: not an interval.
        raise err(f"{label} must be 0 (no interval) or at least {MIN_BOOTSTRAP} resamples for a 95 % "
                  f"interval, got {value}")
    return value


def _check_range(value, bounds, label, err) -> None:
    lo, hi, kind = bounds
    ok_lo = value > lo if kind in ("open", "left-open") else value >= lo
    ok_hi = value < hi if kind in ("open", "right-open") else value <= hi
    if not (ok_lo and ok_hi):
        lb = "(" if kind in ("open", "left-open") else "["
        rb = ")" if kind in ("open", "right-open") else "]"
        raise err(f"{label} must be in {lb}{lo:g}, {hi:g}{rb}, got {quote(value)}")


def load_config(path: str | Path) -> dict[str, Any]:
    """Read a TOML settings file into a validated ``{field: value}`` dict.

    Raises
    ------
    ConfigError
        For a missing or malformed file, an unknown key or a bad value.
    """
    import tomllib

    p = Path(path)
    if "\0" in str(p):  # no OS can open it, and read_text raises ValueError (found by fuzzing)
        raise ConfigError("config file name contains a NUL byte; check the path",
                          path=str(p).replace("\0", "\\0"))
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ConfigError("config file not found; give the path of a TOML file "
                          "(examples in configs/)", path=p) from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ConfigError(f"not valid TOML ({one_line(exc)[:300]}); fix the syntax", path=p) from None
    except OSError as exc:
        raise ConfigError(f"cannot read config ({exc.strerror})", path=p) from None
    except RecursionError:  # tomllib recurses once per level of nesting
        raise ConfigError("not valid TOML for sunshade: arrays or tables nested too deeply; a setting "
                          "is a number, a string, true/false or an X,Y,W,H list", path=p) from None
    except ValueError as exc:  # tomllib's int(): more than 4300 digits
        raise ConfigError(f"not valid TOML ({one_line(exc)[:200]}); fix the value", path=p) from None
    return validate_mapping(_solve_table(data, p), source=str(p))


#: Tables of TOML files that sunshade reads elsewhere (``sunshade.synthetic.ibl.load_ibl_config``:
#: ``[scene]`` and ``[[occluder]]``), named in the message when such a file is given to --config.
_OTHER_TABLES = {"scene": "an IBL scene's (sunshade.synthetic.ibl.load_ibl_config)",
                 "occluder": "an IBL scene's (sunshade.synthetic.ibl.load_ibl_config)"}


def _solve_table(data: dict[str, Any], p: Path) -> dict[str, Any]:
    """The settings of a config: its top-level keys and its ``[solve]`` table (which wins).

    Any other table is an error naming it: a typo (``[solv]``) would otherwise
    drop every setting in it without a word.

    Raises
    ------
    ConfigError
        An unknown table, or a ``solve`` that is not a table.
    """
    solve = data.get("solve", {})
    if not isinstance(solve, dict):
        raise ConfigError(f"'solve' must be a table ([solve]), got {quote(solve)}", path=p)
    table = dict(solve)
    for key, value in data.items():
        if key == "solve":
            continue
        is_table = isinstance(value, dict) or (
            isinstance(value, list) and bool(value) and all(isinstance(v, dict) for v in value))
        if is_table and setting_field(key) is None:
            owner = _OTHER_TABLES.get(key)
            if owner is not None:
                raise ConfigError(f"[{key}] is {owner} table, not a setting of solve; a solve config "
                                  "holds [solve] or top-level keys (configs/levoy.toml)", path=p)
            close = difflib.get_close_matches(str(key), ["solve"], n=1, cutoff=0.6)
            hint = "did you mean [solve]?" if close else "the only table is [solve]"
            raise ConfigError(f"unknown table [{quote(str(key))[1:-1]}]; {hint} (settings may also be "
                              "top-level keys)", path=p)
        table.setdefault(key, value)
    return table


def validate_mapping(table: dict[str, Any], *, source: str) -> dict[str, Any]:
    """Check a config table (or a manifest row) and key it by :class:`Settings` field.

    Parameters
    ----------
    table
        Key as the user wrote it (``sun_zenith``, ``sun-zenith`` or
        ``sun_zenith_deg``) → value [-].
    source
        The file (and row) it came from, for messages [text].

    Returns
    -------
    dict
        Field name → checked value.

    Raises
    ------
    ConfigError
        An unknown key (with the closest valid one) or a bad value, naming the key.
    """
    keys = [setting_key(name) for name in _FIELDS]
    out = {}
    for raw_key, value in table.items():
        key = str(raw_key).replace("-", "_")
        name = setting_field(key)
        if name is None:
            close = difflib.get_close_matches(key, keys, n=1)
            hint = f"; did you mean '{close[0]}'?" if close else f"; valid keys: {', '.join(keys)}"
            raise ConfigError(f"unknown key {quote(str(raw_key))}{hint}", path=source)
        try:
            out[name] = _coerce(name, value, label=f"'{key}'", err=ConfigError)
        except ConfigError as exc:
            raise ConfigError(exc.message, path=source) from None
    return out


def merge_settings(*, config: dict[str, Any] | None = None,
                   flags: dict[str, Any] | None = None) -> Settings:
    """Defaults, then the config file's values, then the flags that were given.

    Parameters
    ----------
    config
        :func:`load_config`'s checked values [-], keyed by field (or by key).
    flags
        The flags, keyed by field (the parser's ``dest``) or by key; None
        means not given [-].

    Returns
    -------
    Settings
        With :attr:`Settings.provenance` saying which fields were given where.
    """
    values: dict[str, Any] = {setting_field(k) or k: v for k, v in (config or {}).items()}
    given = {name: "config" for name in values}
    for key, value in (flags or {}).items():
        if key == "provenance":
            continue
        if value is not None:
            name = setting_field(key) or key
            values[name] = _coerce(name, value, label=setting_flag(name), err=UsageError)
            given[name] = "flag"
    values["provenance"] = tuple(sorted(given.items()))
    try:
        return dataclasses.replace(Settings(), **values)
    except TypeError as exc:  # pragma: no cover - guarded by validate_mapping
        raise ConfigError(str(exc)) from None


def settings_from_keywords(keywords: dict[str, Any], *, config: dict[str, Any] | None = None) -> Settings:
    """Settings from Python keyword arguments, checked as flags are (the Python API's way in).

    Parameters
    ----------
    keywords
        :class:`Settings` field name (``sun_zenith_deg``) → value; the config
        keys (``sun_zenith``) are accepted too [-].
    config
        :func:`load_config`'s values; the keywords win over them [-].

    Returns
    -------
    Settings
        The keywords count as given on the command line (they win over the
        photo's EXIF time and place, as a flag does).

    Raises
    ------
    TypeError
        An unknown keyword, naming the closest field.
    UsageError
        A value of the wrong type or out of range, naming the keyword.
    """
    names = [f for f in _FIELDS]
    values = {}
    for key, value in keywords.items():
        name = setting_field(str(key))
        if name is None:
            close = difflib.get_close_matches(str(key), names, n=1)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            raise TypeError(f"unexpected keyword argument {quote(key)}{hint}")
        if value is not None:
            values[name] = _coerce(name, value, label=f"'{key}'", err=UsageError)
    given = {name: "config" for name in (config or {})}
    merged = dict(config or {})
    merged.update(values)
    given.update({name: "flag" for name in values})
    return dataclasses.replace(Settings(), **merged, provenance=tuple(sorted(given.items())))
