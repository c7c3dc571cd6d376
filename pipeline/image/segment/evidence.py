"""Step 6 of the segmentation: is each edge a cast shadow on one surface?  The physical tests.

Across a cast shadow the light changes from sun + sky to sky alone, and the
surface does not change.  So, per channel c of the camera, the lit/shadow
ratio of a segment of the edge is ``r_c = 1 + (k V − 1) τ_c / V`` … in the
seed's world (V = 1) ``r_c − 1 = (k − 1) τ_c``, where k is the luminance
ratio and ``τ_c = (E_sun,c / E_sky,c) / (E_sun / E_sky)`` depends on the sun's
and the sky's spectra only: the shadow side is bluer (τ_R > 1 > τ_B), by an
amount that is the same along the whole edge whatever the albedo.  An edge
between two materials has its own ratio, usually flat across the channels
(τ ≈ 1), or one that differs from segment to segment.  The tests, per group
of segments with the same ratio signature (:func:`group_segments`):

* **signature** (:func:`signature_test`): the group's τ is not flat, the
  shadow side is the bluer one, and τ lies on what daylight gives (sun
  4000–6500 K, sky 6500–25000 K on the CIE daylight locus, through the
  camera's own matrix: :func:`daylight_signatures`);
* **penumbra**: a monotone ramp, not a step (a step is a material edge or
  an object in the frame: a cast shadow's penumbra is the sun's 0.53° seen
  from the occluder's distance, so it is narrower only at contact);
* **agreement**: the segments' ratios agree within their noise;
* **plausibility**: ``k V − 1 <= ρ_max Ω_sun cos θz / π`` for any real clear
  sky (ρ_max ≈ 1e6) with the true sun; a larger k is sky against ground or a
  backlit object;
* **ground**: both sides on the ground (tiles whose edge is the sky or the
  outside of a fisheye's image circle are rejected before grouping).

The shadow is the group that passes every test (the heaviest if several
do); every other segment is rejected with the reason recorded in
:class:`ShadowEvidence`, and :class:`NoCastShadowError` says why when none
passes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from sunshade.errors import RegionError
from sunshade.image.checks import REASONS, bimodal_region, daylight_signatures, pair_signature, signature_test
from sunshade.image.colorimetry import camera_to_luminance
from sunshade.image.robust import MAD_TO_SIGMA, median
from sunshade.image.segment.margins import model_margins
from sunshade.image.segment.profiles import EDGE_NOT_GROUND, band_sums
from sunshade.physics.colours import (
    DAYLIGHT_SKY_CCT_RANGE_K,
    DAYLIGHT_SUN_CCT_RANGE_K,
    SKY_CCT_K,
    SUN_CCT_K,
)
from sunshade.physics.radiometry import true_sun_solid_angle

__all__ = [
    "RHO_MAX",
    "REASONS",
    "NoCastShadowError",
    "SegmentRatios",
    "Group",
    "ShadowEvidence",
    "daylight_signatures",
    "max_sun_to_sky",
    "segment_ratios",
    "group_segments",
    "signature_test",
    "judge_groups",
    "verify_edges",
    "SHARP_SIGMA_PX",
    "MAX_SCATTER_LN_K",
    "MIN_SEGMENTS",
    "bimodal_region",
    "pair_signature",
]


#: Largest sun/sky luminance ratio of any real clear sky [1]: ρ ≈ 3e5 typically,
#: 1e6 for the cleanest high-altitude air (the plausibility bound on k).
RHO_MAX = 1.0e6



class NoCastShadowError(RegionError):
    """No edge in the frame passes the tests of a cast shadow on one surface.

    Carries the :class:`ShadowEvidence` and the segmentation it was found on
    (``evidence``, ``segmentation``), so the app can still draw the rejected
    edges (``--plot``), and ``after_tests``: what refused the segments that
    passed the edge tests, when a later test did (None when none passed).
    """

    def __init__(self, message: str, *, path=None, evidence=None, segmentation=None,
                 after_tests: str | None = None):
        super().__init__(message, path=path)
        self.evidence = evidence
        self.segmentation = segmentation
        self.after_tests = after_tests

    def with_hint(self, hint: str) -> NoCastShadowError:
        return type(self)(f"{self.message}{hint}", path=self.path, evidence=self.evidence,
                          segmentation=self.segmentation, after_tests=self.after_tests)


def max_sun_to_sky(zenith_deg: float, rho_max: float = RHO_MAX) -> float:
    """Largest E_sun / E_sky of any real clear sky on a horizontal surface [1].

    ``ρ_max Ω_sun cos θz / π`` with the true sun's solid angle at 1 au.

    Parameters
    ----------
    zenith_deg : float
        Solar zenith [°], in [0, 90).
    rho_max : float
        Largest sun/sky luminance ratio [1] (:data:`RHO_MAX`).
    """
    return float(rho_max * float(true_sun_solid_angle()) * math.cos(math.radians(zenith_deg)) / math.pi)


#: Largest robust sd of ln k between the segments of one cast shadow [1].  Why
#: 0.2: ground texture of 15 % gives 0.05-0.1 between segments, 30 % (gravel,
#: cobbles) up to 0.15-0.2; edges of different materials differ by their albedo
#: ratios, tens of per cent.
MAX_SCATTER_LN_K = 0.2

#: A cast shadow's edge spans at least this many edge segments [segments]: fewer
#: cannot show the agreement along the edge (and a few chance material edges can).
MIN_SEGMENTS = 6


@dataclass(frozen=True)
class SegmentRatios:
    """Lit and shadow band means of each edge segment, and what their ratio says.

    Attributes
    ----------
    lit_rgb, shadow_rgb
        (n, 3) band means [DN].
    n_lit, n_shadow
        (n,) cells in each band [cells].
    k
        (n,) luminance ratio [1] (NaN without both bands).
    log_ratio
        (n, 3) ln of the per-channel ratio [1].
    sd_ln_k, sd_chroma
        (n,) noise of ln k and of the chroma of the ratio [1].
    weight
        (n,) ``n_lit n_shadow / (n_lit + n_shadow)`` [cells].
    """

    lit_rgb: np.ndarray = field(repr=False)
    shadow_rgb: np.ndarray = field(repr=False)
    n_lit: np.ndarray = field(repr=False)
    n_shadow: np.ndarray = field(repr=False)
    k: np.ndarray = field(repr=False)
    log_ratio: np.ndarray = field(repr=False)
    sd_ln_k: np.ndarray = field(repr=False)
    sd_chroma: np.ndarray = field(repr=False)
    weight: np.ndarray = field(repr=False)

    @property
    def valid(self) -> np.ndarray:
        return np.isfinite(self.k) & (self.n_lit > 0) & (self.n_shadow > 0)

    @property
    def features(self) -> np.ndarray:
        """(n, 3) what the groups are made of: ln k and the chroma of the ratio (R − G, B − G)."""
        lr = self.log_ratio
        return np.column_stack([np.log(np.where(self.valid, self.k, 1.0)), lr[:, 0] - lr[:, 1],
                                lr[:, 2] - lr[:, 1]])


def segment_ratios(n_lit, n_shadow, rgb_lit, rgb_shadow, y2_lit, y2_shadow, camera_to_xyz,
                   tile_scatter=None) -> SegmentRatios:
    """Band means, ratios and their noise for each segment, from :func:`~sunshade.image.segment.profiles.band_sums`.

    The noise of ln k is the band cells' own scatter over their number
    (doubled: neighbouring cells' texture is correlated), or the scatter of
    the segment's tiles when given and larger; the chroma's is taken as the
    same (grey texture cancels between channels, but the red and blue
    channels' photon noise is larger than the luminance's).

    Parameters
    ----------
    n_lit, n_shadow, rgb_lit, rgb_shadow, y2_lit, y2_shadow : numpy.ndarray
        From :func:`sunshade.image.segment.profiles.band_sums` [cells, DN, DN²].
    camera_to_xyz : array_like
        (3, 3) camera → XYZ.
    tile_scatter : numpy.ndarray, optional
        (n,) standard error of ln k from the segment's tiles [1].
    """
    m = np.asarray(camera_to_xyz, dtype=np.float64)
    nl = np.asarray(n_lit, dtype=np.float64)
    ns = np.asarray(n_shadow, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        lrgb = rgb_lit / nl[:, None]
        srgb = rgb_shadow / ns[:, None]
        yl = camera_to_luminance(lrgb, m)
        ys = camera_to_luminance(srgb, m)
        ok = (nl > 0) & (ns > 0) & (yl > 0) & (ys > 0) & np.all(lrgb > 0, axis=1) & np.all(srgb > 0, axis=1)
        k = np.where(ok, yl / ys, np.nan)
        lr = np.where(ok[:, None], np.log(np.abs(lrgb) / np.abs(srgb)), np.nan)
        var_l = np.maximum(y2_lit / nl - yl * yl, 0.0) / (nl * yl * yl)
        var_s = np.maximum(y2_shadow / ns - ys * ys, 0.0) / (ns * ys * ys)
        sd = 2.0 * np.sqrt(var_l + var_s)
    if tile_scatter is not None:
        sd = np.fmax(sd, np.asarray(tile_scatter, dtype=np.float64))
    sd = np.where(ok, sd, np.inf)
    weight = np.where(ok, nl * ns / np.maximum(nl + ns, 1.0), 0.0)
    return SegmentRatios(lit_rgb=lrgb, shadow_rgb=srgb, n_lit=nl, n_shadow=ns, k=k, log_ratio=lr,
                         sd_ln_k=sd, sd_chroma=sd, weight=weight)


#: Grouping tolerances' floors: ln k and the ratio's chroma [1].  Why: the
#: pairs of one surface scatter by texture (a few per cent in ln k), and a
#: camera matrix and a real sky move the chroma by about a per cent.
GROUP_FLOOR_LN_K = 0.2
GROUP_FLOOR_CHROMA = 0.04


def group_segments(ratios: SegmentRatios, candidates: np.ndarray) -> np.ndarray:
    """(n,) group label of each candidate segment (-1 elsewhere): segments with the same signature.

    Mode seeking on (ln k, the ratio's chroma): the candidate with the
    heaviest compatible neighbourhood (each feature within the quadrature
    sum of both segments' tolerances) seeds a group, the group's centre is
    the weighted median of its members, the members are re-collected about
    it twice; then the next group from what is left.

    Parameters
    ----------
    ratios : SegmentRatios
    candidates : numpy.ndarray
        (n,) segments to group [bool].
    """
    f = ratios.features
    tol = np.column_stack([np.fmax(3.0 * ratios.sd_ln_k, GROUP_FLOOR_LN_K),
                           np.fmax(3.0 * ratios.sd_chroma, GROUP_FLOOR_CHROMA),
                           np.fmax(3.0 * ratios.sd_chroma, GROUP_FLOOR_CHROMA)])
    w = ratios.weight
    label = np.full(f.shape[0], -1, dtype=np.int64)
    left = np.asarray(candidates, dtype=bool) & ratios.valid & np.all(np.isfinite(f), axis=1)
    g = 0
    while left.any():
        idx = np.nonzero(left)[0]
        fi, ti = f[idx], tol[idx]
        comp = np.all(np.abs(fi[:, None, :] - fi[None, :, :])
                      <= np.sqrt(ti[:, None, :] ** 2 + ti[None, :, :] ** 2), axis=2)
        seed = int(np.argmax(comp @ w[idx]))
        members = comp[seed]
        for _ in range(2):
            centre = np.array([_weighted_median(fi[members, j], w[idx][members]) for j in range(3)])
            t_c = np.array([median(ti[members, j]) for j in range(3)])
            members = np.all(np.abs(fi - centre) <= np.sqrt(ti ** 2 + t_c ** 2), axis=1)
            if not members.any():
                members = comp[seed]
                break
        label[idx[members]] = g
        left[idx[members]] = False
        g += 1
    return label


def _weighted_median(v: np.ndarray, w: np.ndarray) -> float:
    order = np.argsort(v)
    cw = np.cumsum(w[order])
    if cw[-1] <= 0:
        return float(median(v))
    return float(v[order][np.searchsorted(cw, 0.5 * cw[-1])])


@dataclass(frozen=True)
class Group:
    """One group of edge segments with the same ratio signature, and what the tests said.

    Attributes
    ----------
    label
        Its label in :func:`group_segments` [1].
    segments
        (m,) its segments [segments].
    k
        Pair-weighted luminance ratio of the group [1].
    tau
        (3,) its signature τ = (V r_c − 1) / (V k − 1) [1].
    tau_sd
        Standard error of τ's R and B components [1].
    daylight_distance
        Distance of τ (R, B) to the nearest daylight signature [1].
    sigma_px
        Median penumbra σ of its segments [px].
    scatter_ln_k
        Robust standard deviation of its segments' ln k [1].
    weight
        Total pair weight [cells].
    reason
        Key of :data:`REASONS`: ``"accepted"`` or why not.
    """

    label: int
    segments: np.ndarray = field(repr=False)
    k: float
    tau: tuple
    tau_sd: float
    daylight_distance: float
    sigma_px: float
    scatter_ln_k: float
    weight: float
    reason: str

    def as_dict(self) -> dict:
        return {"segments": int(self.segments.size), "k": self.k, "signature_tau_rgb": list(self.tau),
                "signature_sd": self.tau_sd, "daylight_distance": self.daylight_distance,
                "penumbra_sigma_px": self.sigma_px, "scatter_ln_k": self.scatter_ln_k,
                "reason": self.reason}


@dataclass(frozen=True)
class ShadowEvidence:
    """What the tests found: the accepted group, every rejected segment's reason, the signature.

    Attributes
    ----------
    reasons
        (n,) key of :data:`REASONS` of each edge segment [text] ("" for a
        segment with no usable bands).
    accepted
        (n,) the segments of the cast shadow [bool].
    groups
        Every group, heaviest first.
    accepted_group
        The chosen group, or None.
    expected_tau
        (3,) τ of the nominal daylight (5500 K sun, 12000 K sky) [1].
    weak
        Reasons the evidence is weak (empty when it is not).
    centres_px
        (n, 2) (x, y) centre of each segment [px] (for the plot).
    max_sun_to_sky
        The plausibility bound on k V − 1 [1].
    """

    reasons: np.ndarray = field(repr=False)
    accepted: np.ndarray = field(repr=False)
    groups: tuple = field(repr=False)
    accepted_group: Group | None
    expected_tau: tuple
    weak: tuple
    centres_px: np.ndarray = field(repr=False)
    max_sun_to_sky: float

    def counts(self) -> dict:
        """Segments by reason [segments]."""
        out: dict = {}
        for r in self.reasons:
            if r:
                out[str(r)] = out.get(str(r), 0) + 1
        return out

    def as_dict(self) -> dict:
        """The JSON ``shadow_evidence`` object."""
        c = self.counts()
        g = self.accepted_group
        return {
            "accepted_segments": c.get("accepted", 0),
            "rejected_segments": {k: v for k, v in c.items() if k != "accepted"},
            "reasons": {k: REASONS[k] for k in c},
            "signature": {
                "measured_tau_rgb": list(g.tau) if g is not None else None,
                "measured_sd": g.tau_sd if g is not None else None,
                "expected_tau_rgb": list(self.expected_tau),
                "expected_from": (f"daylight sun {SUN_CCT_K:g} K, sky {SKY_CCT_K:g} K through the camera "
                                  f"matrix (accepted within 0.06 of sun {DAYLIGHT_SUN_CCT_RANGE_K[0]:g}-"
                                  f"{DAYLIGHT_SUN_CCT_RANGE_K[1]:g} K, sky {DAYLIGHT_SKY_CCT_RANGE_K[0]:g}-"
                                  f"{DAYLIGHT_SKY_CCT_RANGE_K[1]:g} K)"),
                "daylight_distance": g.daylight_distance if g is not None else None,
            },
            "max_sun_to_sky_irradiance": self.max_sun_to_sky,
            "groups": [x.as_dict() for x in self.groups[:8]],
            "weak": bool(self.weak),
            "weak_reasons": list(self.weak),
        }

    def why_not(self) -> str:
        """The refusal's reasons, most frequent first: "rejected 212 segments as ..."."""
        c = {k: v for k, v in self.counts().items() if k != "accepted"}
        if not c:
            return "no edge segment had a band on both sides"
        ranked = sorted(c.items(), key=lambda kv: -kv[1])
        parts = [f"{v} as {REASONS[k]}" for k, v in ranked[:4]]
        rest = ranked[4:]
        if rest:
            n = sum(v for _, v in rest)
            parts.append(f"and {n} for {len(rest)} other reason{'s' if len(rest) > 1 else ''}")
        return "rejected " + "; ".join(parts)


def _group_stats(ratios: SegmentRatios, seg: np.ndarray, sky_view: float, y_row: np.ndarray):
    """Pair-weighted k, τ and τ's standard error (from its segments' scatter) of a group of segments."""
    w = ratios.weight[seg]
    lrgb = (w[:, None] * ratios.lit_rgb[seg]).sum(axis=0) / w.sum()
    srgb = (w[:, None] * ratios.shadow_rgb[seg]).sum(axis=0) / w.sum()
    k = float(y_row @ lrgb / (y_row @ srgb))
    v = float(sky_view)
    with np.errstate(divide="ignore", invalid="ignore"):
        tau = (v * lrgb / srgb - 1.0) / (v * k - 1.0)
        per_seg = (v * np.exp(ratios.log_ratio[seg]) - 1.0) / (v * ratios.k[seg][:, None] - 1.0)
    dev = per_seg[:, [0, 2]] - tau[[0, 2]]
    if seg.size >= 3:
        sd = float(MAD_TO_SIGMA * median(np.abs(dev)) / math.sqrt(seg.size))
    else:
        sd = float(np.nanmax(np.abs(dev))) if seg.size > 1 else 0.02
    return k, tuple(float(x) for x in tau), max(sd, 0.005)


def judge_groups(ratios: SegmentRatios, labels: np.ndarray, profiles, seg_of_profile: np.ndarray, *,
                 camera_to_xyz, sky_view: float, sun_to_sky_max: float, sharp_sigma_px: float,
                 reasons: np.ndarray, centres_px: np.ndarray) -> ShadowEvidence:
    """Test every group and choose the cast shadow: the heaviest group that passes them all.

    Parameters
    ----------
    ratios : SegmentRatios
        Per segment.
    labels : numpy.ndarray
        (n,) group of each segment (:func:`group_segments`), -1 for none.
    profiles : sunshade.image.segment.profiles.Profiles
        The segments' fitted profiles.
    seg_of_profile : numpy.ndarray
        (n,) index into ``profiles`` of each segment (the identity here).
    camera_to_xyz : array_like
        (3, 3) camera → XYZ [1].
    sky_view : float
        V of the shadowed ground [1].
    sun_to_sky_max : float
        Largest E_sun / E_sky (:func:`max_sun_to_sky`) [1].
    sharp_sigma_px : float
        Penumbrae narrower than this are steps [px].
    reasons : numpy.ndarray
        (n,) reasons already found (not ground, too thin) [text]; filled in for the rest.
    centres_px : numpy.ndarray
        (n, 2) segment centres [px].

    Returns
    -------
    ShadowEvidence
    """
    y_row = np.asarray(camera_to_xyz, dtype=np.float64)[1]
    nominal, grid = daylight_signatures(camera_to_xyz)
    groups = []
    v = float(sky_view)
    for g in range(int(labels.max()) + 1 if labels.size and labels.max() >= 0 else 0):
        seg = np.nonzero(labels == g)[0]
        k, tau, tau_sd = _group_stats(ratios, seg, v, y_row)
        sig = np.asarray(profiles.sigma_px)[seg_of_profile[seg]]
        over = np.asarray(profiles.overshoot)[seg_of_profile[seg]]
        lnk = np.log(ratios.k[seg])
        scatter = float(MAD_TO_SIGMA * median(np.abs(lnk - median(lnk)))) if seg.size >= 3 else 0.0
        noise = float(median(ratios.sd_ln_k[seg]))
        reason = None
        sig_reason, dist = signature_test(tau, tau_sd, grid) if k * v > 1 else ("no_direct_sun", math.inf)
        if not k * v > 1:
            reason = "no_direct_sun"
        elif k * v - 1 > sun_to_sky_max:
            reason = "implausible"
        elif sig_reason is not None:
            reason = sig_reason
        elif float(median(sig)) < sharp_sigma_px:
            reason = "sharp"
        elif float(np.mean(over > 0.15)) > 0.3:
            reason = "not_monotone"
        elif scatter > max(MAX_SCATTER_LN_K, 2.0 * noise):
            reason = "disagree"
        elif seg.size < MIN_SEGMENTS:
            reason = "too_small"
        groups.append(Group(label=g, segments=seg, k=k, tau=tau, tau_sd=tau_sd, daylight_distance=dist,
                            sigma_px=float(median(sig)), scatter_ln_k=scatter,
                            weight=float(ratios.weight[seg].sum()), reason=reason or "accepted"))
    groups.sort(key=lambda x: -x.weight)
    passing = [x for x in groups if x.reason == "accepted"]
    chosen = passing[0] if passing else None
    out = reasons.copy()
    final = []
    for x in groups:
        r = x.reason
        if chosen is not None and x is not chosen and r == "accepted":
            r = "other_shadow"
        out[x.segments] = r
        final.append(x if r == x.reason else Group(**{**x.__dict__, "reason": r}))
    weak = []
    if chosen is not None:
        if chosen.segments.size < 2 * MIN_SEGMENTS:
            weak.append(f"only {chosen.segments.size} edge segments in the shadow group")
        if chosen.scatter_ln_k > 0.75 * MAX_SCATTER_LN_K:
            weak.append(f"the edge segments' ratios scatter by {100 * chosen.scatter_ln_k:.0f} %, near the "
                        f"{100 * MAX_SCATTER_LN_K:.0f} % a cast shadow on one surface may show")
        if any(x.reason == "other_shadow" and x.weight > 0.5 * chosen.weight for x in final):
            weak.append("another group of edges passes the tests with a different k")
    accepted = np.zeros(out.shape, dtype=bool)
    if chosen is not None:
        accepted[chosen.segments] = True
    return ShadowEvidence(reasons=out, accepted=accepted, groups=tuple(final),
                          accepted_group=next((x for x in final if x.reason == "accepted"), None),
                          expected_tau=tuple(float(t) for t in nominal), weak=tuple(weak),
                          centres_px=np.asarray(centres_px), max_sun_to_sky=float(sun_to_sky_max))


#: Penumbrae whose own σ (the cells' blur taken out) is under this are sharp
#: steps [px]: a material edge, or an object's outline in the frame.  Why
#: 0.15 px: a step fits σ ≈ 0 on the cells, while the sun's 0.53° seen from an
#: occluder only ~200 px of ground away already gives a 2-px penumbra (σ ≈ 0.5
#: px), whose fit on 2-px cells scatters down to 0.2 px with noise.  Below a
#: cell's resolution the colour signature, not the width, tells a material edge.
SHARP_SIGMA_PX = 0.15

#: Relative bias of k allowed in the verification's bands [1] (the measurement's
#: own margins are stricter: :data:`sunshade.image.segment.margins.MODEL_BIAS`).
VERIFY_BIAS = 1e-2


def verify_edges(edges, seg_sums, profiles, camera_to_xyz, *, band_px: float, sky_view: float,
                 zenith_deg: float, off_ground: np.ndarray | None = None) -> tuple[ShadowEvidence, SegmentRatios]:
    """Test every edge segment as a cast-shadow edge on one surface, and choose the shadow.

    Segments whose edge is off the ground (the sky, outside a fisheye's image
    circle) and segments with no band on one side are rejected first; the
    rest are grouped by their ratio signature and judged
    (:func:`judge_groups`).  The bands are where the segment's own fitted
    profile leaves :data:`VERIFY_BIAS` in k.

    Parameters
    ----------
    edges : sunshade.image.segment.profiles.EdgeCells
    seg_sums : sunshade.image.segment.profiles.BinnedSums
        Per segment.
    profiles : sunshade.image.segment.profiles.Profiles
        The segments' fits.
    camera_to_xyz : array_like
        (3, 3) camera → XYZ [1].
    band_px : float
        Band depth [px].
    sky_view : float
        V of the shadowed ground [1].
    zenith_deg : float
        Solar zenith [°] (0 gives the loosest plausibility bound).
    off_ground : numpy.ndarray, optional
        (n,) segments one of whose sides is mostly off the ground near the edge
        (:func:`sunshade.image.segment.core.off_ground_sides`): rejected as not ground.

    Returns
    -------
    evidence : ShadowEvidence
    ratios : SegmentRatios
        Per segment at the verification's bands.
    """
    n = edges.n_segments
    reasons = np.full(n, "", dtype=object)
    k_guess = np.where(profiles.fitted, profiles.lit_level / np.maximum(profiles.shadow_level, 1e-30), 2.0)
    m_l, m_s = model_margins(profiles, np.where(np.isfinite(k_guess) & (k_guess > 1.0), k_guess, 2.0),
                             edges.unit_px, bias=VERIFY_BIAS)
    # A fit as wide as the reach (noise, or a neighbouring edge) must not leave no band at all.
    top = max(edges.reach_px - band_px, edges.unit_px)
    m_l, m_s = np.minimum(m_l, top), np.minimum(m_s, top)
    ratios = segment_ratios(*band_sums(seg_sums, edges.unit_px, m_l, m_s, band_px), camera_to_xyz)
    ok_t = edges.segment_of_tile >= 0
    seg_t = edges.segment_of_tile[ok_t]
    off = np.bincount(seg_t, weights=(edges.edge_kind[ok_t] == EDGE_NOT_GROUND), minlength=n)
    tiles = np.bincount(seg_t, minlength=n)
    reasons[off > 0.5 * np.maximum(tiles, 1)] = "not_ground"
    if off_ground is not None:
        reasons[np.asarray(off_ground, dtype=bool)] = "not_ground"
    has_sides = (seg_sums.count[:, 0].sum(axis=1) > 0) & (seg_sums.count[:, 1].sum(axis=1) > 0)
    reasons[(reasons == "") & has_sides & ~ratios.valid] = "too_thin"
    reasons[(reasons == "") & ~profiles.fitted & ratios.valid] = "no_direct_sun"
    candidates = (reasons == "") & ratios.valid
    labels = group_segments(ratios, candidates)
    centres = _segment_centres(edges)
    evidence = judge_groups(ratios, labels, profiles, np.arange(n), camera_to_xyz=camera_to_xyz,
                            sky_view=sky_view, sun_to_sky_max=max_sun_to_sky(min(max(zenith_deg, 0.0), 89.0)),
                            sharp_sigma_px=SHARP_SIGMA_PX, reasons=reasons, centres_px=centres)
    return evidence, ratios


def _segment_centres(edges) -> np.ndarray:
    """(n_segments, 2) (x, y) mean centre of each segment's tiles [px]."""
    ok = edges.segment_of_tile >= 0
    t = np.nonzero(ok)[0]
    seg = edges.segment_of_tile[ok]
    c = edges.tile_centres_px(t)
    n = max(edges.n_segments, 1)
    cnt = np.maximum(np.bincount(seg, minlength=n), 1)
    return np.column_stack([np.bincount(seg, weights=c[:, 0], minlength=n) / cnt,
                            np.bincount(seg, weights=c[:, 1], minlength=n) / cnt])[:edges.n_segments]
