"""A linear RAW camera: colour matrix, CFA, exposure, noise and quantisation.

The camera is exactly linear in scene radiance and its spectral response is,
by construction, the DNG ``ColorMatrix`` it declares (CIE XYZ -> camera
native), so a pipeline that converts camera RGB to CIE Y with the inverse of
that matrix recovers luminance ratios exactly (noise-free mode) — the known
answer the tests need.

Exposure calibration follows the saturation-based speed of ISO 12232: the
focal-plane exposure that saturates the sensor is :math:`H_{sat} = 78/S`
[lx s], and the focal plane sees :math:`H = q L t / N^2` with :math:`q =
0.65`.  Hence a camera-native channel value :math:`c` (in the same units as
the luminance it came from, [cd m-2]) reaches the white level when
:math:`c\\,t\\,S / N^2 = 78/q = 120` [cd s m-2].  A mid-grey card in full
sun at 1/500 s, f/8, ISO 100 then sits at about 15 % of full scale.

References
----------
.. [1] ISO 12232:2019, Photography — Digital still cameras — Determination of
   exposure index, ISO speed ratings, standard output sensitivity, and
   recommended exposure index (saturation-based speed, Section 6).
.. [2] Adobe, Digital Negative (DNG) Specification 1.4.0.0 (2012), Chapter 6
   "Mapping Camera Color Space to CIE XYZ Space".
.. [3] Adobe DNG Converter colour matrices as tabulated in LibRaw's
   ``colordata.cpp`` (``adobe_coeff``).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from sunshade.image.exposure import Exposure

__all__ = [
    "CFA_PATTERNS",
    "NOISE_MODES",
    "SATURATION_LUMINANCE_EXPOSURE",
    "cfa_site_channels",
    "DEFAULT_EXPOSURE",
    "exposure_truth",
    "CameraModel",
    "CAMERAS",
    "get_camera",
]


#: Supported 2x2 Bayer layouts, read row by row (top-left, top-right, bottom-left, bottom-right).
CFA_PATTERNS = ("RGGB", "BGGR", "GRBG", "GBRG")


#: ``none``: exact (quantisation and clipping only); ``low``: shot and read noise
#: with the base-ISO gain whatever the ISO; ``iso``: the gain follows the image's ISO.
NOISE_MODES = ("none", "low", "iso")


#: :math:`78/q` with :math:`q = 0.65` [cd s m-2]: the ISO-normalised luminance
#: exposure :math:`L t S / N^2` at which a camera-native channel saturates.
SATURATION_LUMINANCE_EXPOSURE = 78.0 / 0.65


_CHANNEL_INDEX = {"R": 0, "G": 1, "B": 2}


def cfa_site_channels(cfa: str) -> tuple[int, int, int, int]:
    """Colour index (0 R, 1 G, 2 B) of each 2x2 site, row by row.

    Parameters
    ----------
    cfa
        One of :data:`CFA_PATTERNS`, e.g. ``"RGGB"``.

    Returns
    -------
    tuple of int
        Four channel indices, e.g. ``(0, 1, 1, 2)`` for RGGB — the DNG
        ``CFAPattern`` tag's bytes.

    Examples
    --------
    >>> cfa_site_channels("GBRG")
    (1, 2, 0, 1)
    """
    cfa = str(cfa).upper()
    if cfa not in CFA_PATTERNS:
        raise ValueError(f"cfa must be one of {', '.join(CFA_PATTERNS)}, got {cfa!r}")
    return tuple(_CHANNEL_INDEX[c] for c in cfa)


#: The exposure of a synthetic image whose settings are not given: 1/500 s,
#: f/8, ISO 100 (a grey card in full sun then sits at about 15 % of full scale).
DEFAULT_EXPOSURE = Exposure(exposure_time_s=1.0 / 500.0, f_number=8.0, iso=100.0)


def exposure_truth(exposure: Exposure) -> dict:
    """An image's exposure as ``truth.json`` records it.

    Parameters
    ----------
    exposure
        A complete :class:`sunshade.image.exposure.Exposure` (t [s], N [1], S [1]).

    Returns
    -------
    dict
        ``exposure_time_s`` [s], ``f_number`` [1], ``iso`` [1] and
        ``exposure_scale_s`` = t · S / N² [s]
        (:attr:`~sunshade.image.exposure.Exposure.luminance_exposure_s`).
    """
    return {"exposure_time_s": float(exposure.exposure_time_s), "f_number": float(exposure.f_number),
            "iso": float(exposure.iso), "exposure_scale_s": float(exposure.luminance_exposure_s)}


@dataclass(frozen=True)
class CameraModel:
    """A linear Bayer camera described the way a DNG describes it.

    Parameters
    ----------
    name
        Preset key, e.g. ``"canon-eos-5d-mark-ii"``.
    make, model
        TIFF ``Make`` / ``Model`` strings.
    XYZ_to_camera
        3x3 DNG ``ColorMatrix`` [1] (CIE XYZ -> camera native, row-major),
        calibrated for D65; also the simulated sensor's exact response.
    cfa
        Bayer layout, one of :data:`CFA_PATTERNS`.
    bits
        Bit depth of the stored values [bit], 12, 14 or 16.
    black_level
        Black level [DN]: one value, or four per CFA site in row-major order.
    white_level
        Saturation (white) level [DN], above every black level.
    base_iso
        ISO speed at unity analogue gain [1].
    full_well_e
        Electrons at the white level at ``base_iso`` [e-].
    read_noise_e
        Read noise standard deviation at the sensor [e-].
    saturation_luminance_exposure
        :math:`L t S / N^2` at which a camera-native channel reaches the white
        level [cd s m-2]; see the module docstring.
    calibration_note
        Where the matrix comes from.
    """

    name: str
    make: str
    model: str
    XYZ_to_camera: tuple
    cfa: str = "RGGB"
    bits: int = 14
    black_level: int | tuple = 1024
    white_level: int = 15600
    base_iso: float = 100.0
    full_well_e: float = 60000.0
    read_noise_e: float = 8.0
    saturation_luminance_exposure: float = SATURATION_LUMINANCE_EXPOSURE
    calibration_note: str = ""
    _matrix: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        m = np.asarray(self.XYZ_to_camera, dtype=np.float64).reshape(3, 3)
        if not np.all(np.isfinite(m)) or abs(np.linalg.det(m)) < 1e-9:
            raise ValueError(f"camera {self.name!r}: XYZ_to_camera must be an invertible 3x3 matrix")
        object.__setattr__(self, "XYZ_to_camera", tuple(tuple(float(v) for v in row) for row in m))
        object.__setattr__(self, "_matrix", m)
        object.__setattr__(self, "cfa", str(self.cfa).upper())
        cfa_site_channels(self.cfa)
        if self.bits not in (12, 14, 16):
            raise ValueError(f"camera {self.name!r}: bits must be 12, 14 or 16, got {self.bits!r}")
        black = self.black_per_site
        if not (0 <= min(black) and max(black) < self.white_level <= 2 ** self.bits - 1):
            raise ValueError(f"camera {self.name!r}: need 0 <= black_level < white_level <= "
                             f"{2 ** self.bits - 1} for {self.bits} bits, got black {self.black_level!r} "
                             f"and white {self.white_level!r}")
        for attr in ("base_iso", "full_well_e", "saturation_luminance_exposure"):
            if not getattr(self, attr) > 0:
                raise ValueError(f"camera {self.name!r}: {attr} must be > 0")
        if self.read_noise_e < 0:
            raise ValueError(f"camera {self.name!r}: read_noise_e must be >= 0")

    # -- derived -------------------------------------------------------------
    @property
    def matrix(self) -> np.ndarray:
        """``XYZ_to_camera`` as a float64 (3, 3) array (a copy)."""
        return self._matrix.copy()

    @property
    def black_per_site(self) -> tuple[int, int, int, int]:
        """Black level of each 2x2 site, row-major [DN]."""
        b = self.black_level
        if np.ndim(b) == 0:
            return (int(b),) * 4
        b = tuple(int(v) for v in b)
        if len(b) != 4:
            raise ValueError(f"camera {self.name!r}: black_level needs 1 or 4 values, got {len(b)}")
        return b

    @property
    def site_channels(self) -> tuple[int, int, int, int]:
        """Colour index (0 R, 1 G, 2 B) of each 2x2 site, row-major."""
        return cfa_site_channels(self.cfa)

    def with_options(self, *, cfa: str | None = None, bits: int | None = None) -> "CameraModel":
        """A copy with another CFA layout and/or bit depth.

        Changing the bit depth rescales black and white levels by the power of
        two between depths, as a camera's ADC mode would.

        Parameters
        ----------
        cfa
            New layout, or None to keep it.
        bits
            New bit depth [bit] (12, 14 or 16), or None to keep it.
        """
        changes = {}
        if cfa is not None:
            changes["cfa"] = str(cfa).upper()
            cfa_site_channels(changes["cfa"])
        if bits is not None and bits != self.bits:
            if bits not in (12, 14, 16):
                raise ValueError(f"bits must be 12, 14 or 16, got {bits!r}")
            f = 2.0 ** (bits - self.bits)
            black = self.black_level
            changes["black_level"] = (int(round(black * f)) if np.ndim(black) == 0
                                      else tuple(int(round(v * f)) for v in black))
            changes["white_level"] = min(int(round((self.white_level + 1) * f)) - 1, 2 ** bits - 1)
            changes["bits"] = bits
        return dataclasses.replace(self, **changes) if changes else self

    def electrons_per_dn(self, iso: float, noise: str = "iso") -> float:
        """Conversion gain [e- / DN] at ``iso``.

        With ``noise="low"`` the base-ISO gain is used whatever the ISO (the
        cleanest image the sensor can give at that DN level).
        """
        iso_eff = self.base_iso if noise == "low" else max(float(iso), 1e-9)
        # Full well is reached at the white level at base ISO; raising ISO amplifies.
        span = self.white_level - min(self.black_per_site)
        return self.full_well_e * (self.base_iso / iso_eff) / span

    def neutral(self, XYZ) -> np.ndarray:
        """Camera-native neutral of an illuminant, normalised to max 1 (DNG ``AsShotNeutral``).

        Parameters
        ----------
        XYZ
            Illuminant tristimulus values [any consistent unit].
        """
        c = self._matrix @ np.asarray(XYZ, dtype=np.float64)
        return c / c.max()

    def dn_per_signal(self, exposure: Exposure) -> float:
        """DN above black per unit camera-native signal [DN per cd m-2]."""
        return (self.white_level - max(self.black_per_site)) * exposure.luminance_exposure_s \
            / self.saturation_luminance_exposure

    # -- imaging -------------------------------------------------------------
    def expose(self, site_signals, exposure: Exposure, *, noise: str = "none",
               rng: np.random.Generator | None = None) -> np.ndarray:
        """Record a CFA mosaic.

        Parameters
        ----------
        site_signals
            Callable ``f(dy, dx, channel) -> ndarray`` giving the camera-native
            signal [cd m-2] (``XYZ_to_camera @ XYZ`` of the reflected
            radiance) of CFA channel ``channel`` on the sub-grid
            ``[dy::2, dx::2]``.  Only one quarter-size plane is alive at a
            time, which keeps 24 MP frames cheap.
        exposure
            Shutter, aperture and ISO.
        noise
            One of :data:`NOISE_MODES`.
        rng
            Random generator for the noise; required unless ``noise="none"``.

        Returns
        -------
        numpy.ndarray
            (H, W) uint16 mosaic [DN], black level included, clipped to
            [0, white_level].
        """
        if noise not in NOISE_MODES:
            raise ValueError(f"noise must be one of {', '.join(NOISE_MODES)}, got {noise!r}")
        if noise != "none" and rng is None:
            raise ValueError("a random generator is needed when noise is not 'none'")
        planes = {}
        scale = self.dn_per_signal(exposure)
        e_per_dn = self.electrons_per_dn(exposure.iso, noise)
        for site, ch in enumerate(self.site_channels):
            dy, dx = divmod(site, 2)
            dn = np.asarray(site_signals(dy, dx, ch), dtype=np.float64) * scale
            if noise != "none":
                # Shot noise lives in electrons; read noise is added after the
                # photo-site, so both pass through the same conversion gain.
                # Capped at 4x white: such a site clips anyway, and an overexposed scene's
                # expectation would otherwise overflow numpy's Poisson ("lam value too large").
                electrons = rng.poisson(np.clip(dn, 0.0, 4.0 * self.white_level) * e_per_dn).astype(np.float64)
                if self.read_noise_e > 0:
                    electrons += rng.normal(0.0, self.read_noise_e, size=electrons.shape)
                dn = electrons / e_per_dn
            dn += self.black_per_site[site]
            planes[(dy, dx)] = np.clip(np.rint(dn), 0, self.white_level).astype(np.uint16)
        h = planes[(0, 0)].shape[0] + planes[(1, 0)].shape[0]
        w = planes[(0, 0)].shape[1] + planes[(0, 1)].shape[1]
        mosaic = np.empty((h, w), dtype=np.uint16)
        for (dy, dx), p in planes.items():
            mosaic[dy::2, dx::2] = p
        return mosaic

    def as_dict(self) -> dict:
        """JSON-ready description (for ``truth.json``)."""
        return {
            "name": self.name, "make": self.make, "model": self.model,
            "cfa": self.cfa, "bits": self.bits,
            "black_level": (self.black_level if np.ndim(self.black_level) == 0
                            else list(self.black_per_site)),
            "black_level_per_site": list(self.black_per_site),
            "white_level": self.white_level,
            "color_matrix_XYZ_to_camera": [list(r) for r in self.XYZ_to_camera],
            "calibration_illuminant": "D65",
            "base_iso": self.base_iso, "full_well_e": self.full_well_e,
            "read_noise_e": self.read_noise_e,
            "saturation_luminance_exposure_cd_s_m2": self.saturation_luminance_exposure,
            "calibration_note": self.calibration_note,
        }


def _cm(*values):
    return tuple(tuple(v / 10000.0 for v in values[i:i + 3]) for i in (0, 3, 6))


#: Named presets.  Matrices are Adobe's D65 ``ColorMatrix2`` (ref. [3]) unless noted.
CAMERAS: dict[str, CameraModel] = {
    "canon-eos-5d-mark-ii": CameraModel(
        name="canon-eos-5d-mark-ii", make="Canon", model="Canon EOS 5D Mark II",
        XYZ_to_camera=_cm(4716, 603, -830, -7798, 15474, 2480, -1496, 1937, 6651),
        cfa="RGGB", bits=14, black_level=1024, white_level=15600,
        base_iso=100.0, full_well_e=62000.0, read_noise_e=23.0,
        calibration_note="Adobe ColorMatrix2 (D65)"),
    "nikon-d3": CameraModel(
        name="nikon-d3", make="NIKON CORPORATION", model="NIKON D3",
        XYZ_to_camera=_cm(8139, -2171, -663, -8747, 16541, 2295, -1925, 2008, 8093),
        cfa="RGGB", bits=14, black_level=0, white_level=15520,
        base_iso=200.0, full_well_e=65000.0, read_noise_e=5.5,
        calibration_note="Adobe ColorMatrix2 (D65)"),
    "gopro-hero6": CameraModel(
        name="gopro-hero6", make="GoPro", model="HERO6 Black",
        XYZ_to_camera=_cm(10344, -4210, -620, -2315, 10625, 1948, 93, 1058, 5541),
        cfa="RGGB", bits=14, black_level=0, white_level=16383,
        base_iso=100.0, full_well_e=5000.0, read_noise_e=2.5,
        calibration_note="ColorMatrix2 of the GoPro HERO6 sample DNG (calibrated for D50, "
                         "declared here as the D65 matrix of the simulated sensor)"),
    "generic-16bit": CameraModel(
        name="generic-16bit", make="sunshade", model="Synthetic 16-bit",
        XYZ_to_camera=_cm(4716, 603, -830, -7798, 15474, 2480, -1496, 1937, 6651),
        cfa="BGGR", bits=16, black_level=(4096, 4100, 4092, 4104), white_level=65000,
        base_iso=100.0, full_well_e=50000.0, read_noise_e=3.0,
        calibration_note="5D Mark II matrix with per-site black levels"),
}


def get_camera(name: str) -> CameraModel:
    """Look up a preset of :data:`CAMERAS` by name (case-insensitive)."""
    key = str(name).lower()
    if key not in CAMERAS:
        raise KeyError(f"unknown camera {name!r}; choose one of {', '.join(CAMERAS)}")
    return CAMERAS[key]
