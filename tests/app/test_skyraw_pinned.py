"""``measure_bracket``'s numbers pinned: a faster merge, grid or sun search must not move them.

The values were measured by the code before issue 17's speed work (main at
b3ed89c) on small synthetic brackets that cover every path of the merge and
the lens grid: a noisy 3-frame bracket with an ND frame, a tilted wide
equidistant lens, a GainMap falloff, a single frame with a clipped sun, a gap
in the bracket, a given circle with a rotation to north, and a LinearRaw DNG.
The merge runs in float32, so its sums may move in the last digits: integrals
are held to 1e-5 relative, directions to 1e-4°, counts exactly.
"""

from __future__ import annotations

import numpy as np
import pytest

from sunshade.app.skyraw import BracketRequest, measure_bracket
from sunshade.synthetic.skybracket import SkyBracketSpec, render_sky_bracket

SMALL = {"width": 576, "height": 384}

#: Case → (spec, extra request options).
CASES = {
    "nd-bracket": (SkyBracketSpec(**SMALL, frames=3, stops=3.0, seed=7), {}),
    "tilted-wide": (SkyBracketSpec(**SMALL, projection="equidistant", fov_deg=220.0, tilt_deg=20.0,
                                   tilt_azimuth_deg=135.0, sun_zenith_deg=50.0, seed=3), {}),
    "gainmap": (SkyBracketSpec(**SMALL, falloff_corner=0.5, sky_type=5, sun_zenith_deg=20.0, seed=5), {}),
    "clipped-single": (SkyBracketSpec(**SMALL, frames=1, nd_stops=0.0, seed=2), {}),
    "gap": (SkyBracketSpec(**SMALL, frames=2, stops=1.0, seed=4), {}),
    "circle-given": (SkyBracketSpec(**SMALL, projection="stereographic", sun_azimuth_deg=100.0, seed=6),
                     {"circle": (288.0, 192.0, 191.0), "rotate_deg": 30.0}),
}

KEYS = ("sun_sky_luminance_ratio", "sun_sky_luminance_ratio_equivalent", "sun_sky_luminance_ratio_apparent",
        "sun_irradiance_horizontal", "sun_irradiance_normal", "sky_irradiance_horizontal",
        "total_irradiance_horizontal", "sky_mean_luminance", "sun_fraction", "sun_apparent_solid_angle_sr",
        "sky_solid_angle_sr", "hemisphere_coverage", "sky_median_luminance", "sun_background_luminance",
        "sun_peak_luminance")
ANGLES = ("sun_zenith_deg", "sun_azimuth_deg")
EXACT = ("sun_found", "sun_clipped", "sun_pixels")
FRAME_KEYS = ("clipped_fraction", "near_black_fraction", "used_fraction", "energy_share")


def measure_case(name, tmp_path):
    spec, extra = CASES[name]
    if name == "linear-raw":
        return measure_bracket([_linear_raw(tmp_path)], BracketRequest(projection="equisolid"))
    paths, truth = render_sky_bracket(spec, tmp_path)
    req = {"projection": spec.projection, "fov_deg": spec.fov_deg, "nd_stops": truth["nd"],
           "camera_tilt_deg": spec.tilt_deg, "camera_azimuth_deg": spec.tilt_azimuth_deg, **extra}
    return measure_bracket(paths, BracketRequest(**req))


def _linear_raw(tmp_path):
    from sunshade.image.exposure import Exposure
    from sunshade.synthetic.camera import get_camera
    from sunshade.synthetic.writers import write_linear_dng

    tmp_path.mkdir(parents=True, exist_ok=True)
    h, w = 200, 300
    yy, xx = np.mgrid[0:h, 0:w]
    r2 = (xx + 0.5 - 150) ** 2 + (yy + 0.5 - 100) ** 2
    sky = 130 + 40 * np.exp(-r2 / 6000.0)
    stored = np.repeat(np.where(r2 <= 100 ** 2, sky, 100)[..., None], 3, axis=2).astype(np.uint16)
    stored[..., 2] = np.where(r2 <= 100 ** 2, stored[..., 2] + 20, 100)
    stored[80:83, 160:163] = 60000  # the sun, 2000x the sky, off the zenith
    return write_linear_dng(tmp_path / "lin.dng", stored, get_camera("canon-eos-5d-mark-ii"),
                            Exposure(0.001, 8.0, 100.0), black=(100, 100, 100), white=(65535,) * 3)


CASES["linear-raw"] = (None, {})


def summary(m) -> dict:
    d = m.to_dict()
    out = {k: d[k] for k in KEYS + ANGLES + EXACT}
    out["gap"] = d["bracket_gap_fraction"]
    out["circle"] = [d["circle"].get(k) for k in ("cx_px", "cy_px", "radius_px")]
    out["frames"] = [[f[k] for k in FRAME_KEYS] for f in d["frames"]]
    return out


#: Measured by main at b3ed89c (before the speed work) with ``summary``, with one rule made
#: robust first: a rim tile exactly a quarter lit (16 of its 8 x 8 sub-points) is kept, where
#: main let the last bit of its solid angle's sum decide (it dropped two such tiles of
#: clipped-single: rho 535.7491 there, 535.7400 with the rule; the other cases are unchanged).
PINNED: dict = {'circle-given': {'circle': [288.0, 192.0, 191.0],
                  'frames': [[0.16897222987872107, 0.0, 0.8310277701212789, 0.2452461983719742],
                             [0.0008355154355016538,
                              0.0007493798235942668,
                              0.9984151047409041,
                              0.1747225052454689],
                             [0.0, 0.9962617144432194, 0.003738285556780595, 0.5800312963825569]],
                  'gap': 0.0,
                  'hemisphere_coverage': 0.9996632134551333,
                  'sky_irradiance_horizontal': 18580.84905421239,
                  'sky_mean_luminance': 6204.646554490358,
                  'sky_median_luminance': 5362.747774913238,
                  'sky_solid_angle_sr': 6.281069214909223,
                  'sun_apparent_solid_angle_sr': 0.023901160641443528,
                  'sun_azimuth_deg': 130.34985620500728,
                  'sun_background_luminance': 18055.87037836805,
                  'sun_clipped': False,
                  'sun_found': True,
                  'sun_fraction': 0.82772893250431,
                  'sun_irradiance_horizontal': 89277.36140632982,
                  'sun_irradiance_normal': 109055.67775301724,
                  'sun_peak_luminance': 72727190.16511302,
                  'sun_pixels': 66,
                  'sun_sky_luminance_ratio': 258693.6869905411,
                  'sun_sky_luminance_ratio_apparent': 735.3807263074906,
                  'sun_sky_luminance_ratio_equivalent': 271385.8470217099,
                  'sun_zenith_deg': 35.05002382783688,
                  'total_irradiance_horizontal': 107858.21046054222},
 'clipped-single': {'circle': [288.21226516528657, 192.17869417419453, 192.01339924753157],
                    'frames': [[0.006363667383219026, 0.0, 0.993636332616781, 1.0]],
                    'gap': 0.0,
                    'hemisphere_coverage': 0.9992183997865689,
                    'sky_irradiance_horizontal': 18424.12977714348,
                    'sky_mean_luminance': 6161.379846507174,
                    'sky_median_luminance': 5375.683904465309,
                    'sky_solid_angle_sr': 6.278274368202467,
                    'sun_apparent_solid_angle_sr': 0.07811409680582102,
                    'sun_azimuth_deg': 134.9158946273243,
                    'sun_background_luminance': 15517.771564263483,
                    'sun_clipped': True,
                    'sun_found': True,
                    'sun_fraction': 0.009728227652668323,
                    'sun_irradiance_horizontal': 180.99488825123433,
                    'sun_irradiance_normal': 224.2732263605363,
                    'sun_peak_luminance': 29519.507577128017,
                    'sun_pixels': 360,
                    'sun_sky_luminance_ratio': 535.739963373624,
                    'sun_sky_luminance_ratio_apparent': 0.46598295542845536,
                    'sun_sky_luminance_ratio_equivalent': 562.8529102491303,
                    'sun_zenith_deg': 36.98103664096179,
                    'total_irradiance_horizontal': 18605.124665394713},
 'gainmap': {'circle': [288.1960752034477, 192.1939715415938, 192.01797655796622],
             'frames': [[0.0012455212421088552, 0.0, 0.9987544787578911, 0.21197021033634778],
                        [0.0009213444804640846, 0.0026616618324518, 0.9964169936870841, 0.026880066355623657],
                        [0.0, 0.9897628391059546, 0.010237160894045385, 0.7611497233080285]],
             'gap': 7.677870670534038e-05,
             'hemisphere_coverage': 0.9992068528836905,
             'sky_irradiance_horizontal': 15732.929082901777,
             'sky_mean_luminance': 5010.9020080860255,
             'sky_median_luminance': 5008.8275256994875,
             'sky_solid_angle_sr': 6.27820181687196,
             'sun_apparent_solid_angle_sr': 0.023433111808198213,
             'sun_azimuth_deg': 135.06498569062387,
             'sun_background_luminance': 5007.494904429711,
             'sun_clipped': False,
             'sun_found': True,
             'sun_fraction': 0.8667382214285434,
             'sun_irradiance_horizontal': 102327.39737796408,
             'sun_irradiance_normal': 108896.21462800213,
             'sun_peak_luminance': 118044605.94502188,
             'sun_pixels': 108,
             'sun_sky_luminance_ratio': 319853.7671383001,
             'sun_sky_luminance_ratio_apparent': 927.3996097284667,
             'sun_sky_luminance_ratio_equivalent': 320042.50983960886,
             'sun_zenith_deg': 20.00830348974956,
             'total_irradiance_horizontal': 118060.32646086586},
 'gap': {'circle': [288.21144216216635, 192.17865946173464, 192.01282015463582],
         'frames': [[0.006432129939261584, 0.0, 0.9935678700607384, 0.2899330277623385],
                    [0.0, 0.9838173070361018, 0.01618269296389818, 0.7100669722376616]],
         'gap': 0.004145908687640756,
         'hemisphere_coverage': 0.9992120761156119,
         'sky_irradiance_horizontal': 18595.662201181014,
         'sky_mean_luminance': 6193.6231791769505,
         'sky_median_luminance': 5343.795152379927,
         'sky_solid_angle_sr': 6.278234635406023,
         'sun_apparent_solid_angle_sr': 0.024302310037072762,
         'sun_azimuth_deg': 135.05045633152892,
         'sun_background_luminance': 16540.942992972537,
         'sun_clipped': False,
         'sun_found': True,
         'sun_fraction': 0.8273327231090226,
         'sun_irradiance_horizontal': 89100.84252172813,
         'sun_irradiance_normal': 108787.45497941773,
         'sun_peak_luminance': 101450220.79659984,
         'sun_pixels': 112,
         'sun_sky_luminance_ratio': 258516.71821949244,
         'sun_sky_luminance_ratio_apparent': 722.7473041510905,
         'sun_sky_luminance_ratio_equivalent': 270502.72073719575,
         'sun_zenith_deg': 35.013997835763575,
         'total_irradiance_horizontal': 107696.50472290914},
 'linear-raw': {'circle': [149.99999999999883, 100.00000000000165, 99.99568302135728],
                'frames': [[0.0, 0.0, 1.0, 1.0]],
                'gap': 0.0,
                'hemisphere_coverage': 0.9993589395921636,
                'sky_irradiance_horizontal': 292.6950678017128,
                'sky_mean_luminance': 84.10526621699418,
                'sky_median_luminance': 80.55333523035955,
                'sky_solid_angle_sr': 6.279157405844055,
                'sun_apparent_solid_angle_sr': 0.021201830517478232,
                'sun_azimuth_deg': 328.1340223066377,
                'sun_background_luminance': 114.13928473631736,
                'sun_clipped': False,
                'sun_found': True,
                'sun_fraction': 0.3825593860782001,
                'sun_irradiance_horizontal': 181.35063182047503,
                'sun_irradiance_normal': 190.38941210080682,
                'sun_peak_luminance': 105884.14864141218,
                'sun_pixels': 106,
                'sun_sky_luminance_ratio': 33317.63756530565,
                'sun_sky_luminance_ratio_apparent': 106.76926288832027,
                'sun_sky_luminance_ratio_equivalent': 30076.815924463473,
                'sun_zenith_deg': 17.72295235575886,
                'total_irradiance_horizontal': 474.04569962218784},
 'nd-bracket': {'circle': [288.2077972635408, 192.18600904069308, 192.01800257806207],
                'frames': [[0.16095434693599017, 0.0, 0.8390456530640098, 0.16953264192806247],
                           [0.0009468404531186024,
                            0.0025334379691551796,
                            0.9965197215777262,
                            0.1256256422305378],
                           [0.0, 0.9895079841681452, 0.010492015831854783, 0.7048417158413998]],
                'gap': 5.971065920567763e-05,
                'hemisphere_coverage': 0.9992067619374387,
                'sky_irradiance_horizontal': 18566.419854107506,
                'sky_mean_luminance': 6189.592192312046,
                'sky_median_luminance': 5378.979338483016,
                'sky_solid_angle_sr': 6.278201245439806,
                'sun_apparent_solid_angle_sr': 0.024300998252140334,
                'sun_azimuth_deg': 135.0490850252487,
                'sun_background_luminance': 18055.04200839533,
                'sun_clipped': False,
                'sun_found': True,
                'sun_fraction': 0.8287333808919347,
                'sun_irradiance_horizontal': 89840.10998106419,
                'sun_irradiance_normal': 109687.26983383976,
                'sun_peak_luminance': 101262958.37184723,
                'sun_pixels': 112,
                'sun_sky_luminance_ratio': 260824.74254238163,
                'sun_sky_luminance_ratio_apparent': 729.2393186380701,
                'sun_sky_luminance_ratio_equivalent': 273169.7019936173,
                'sun_zenith_deg': 35.010969011932836,
                'total_irradiance_horizontal': 108406.52983517165},
 'tilted-wide': {'circle': [288.1066306586225, 192.31134034298168, 191.94385928330937],
                 'frames': [[0.24117295543793751, 0.0, 0.7588270445620625, 0.17943236080961356],
                            [0.0009219737066757726,
                             0.0022281031244664505,
                             0.9968499231688578,
                             0.2946102820299033],
                            [0.0, 0.9898070684650845, 0.010192931534915486, 0.5259573571604832]],
                 'gap': 4.268396790165614e-05,
                 'hemisphere_coverage': 0.9999816633599847,
                 'sky_irradiance_horizontal': 26975.037609830066,
                 'sky_mean_luminance': 9961.505652877078,
                 'sky_median_luminance': 7594.122103353118,
                 'sky_solid_angle_sr': 6.28307009467246,
                 'sun_apparent_solid_angle_sr': 0.024065779992189135,
                 'sun_azimuth_deg': 134.99172136614814,
                 'sun_background_luminance': 33148.968857957356,
                 'sun_clipped': False,
                 'sun_found': True,
                 'sun_fraction': 0.722406359745886,
                 'sun_irradiance_horizontal': 70199.51431843702,
                 'sun_irradiance_normal': 109038.70147659133,
                 'sun_peak_luminance': 70805071.48269442,
                 'sun_pixels': 63,
                 'sun_sky_luminance_ratio': 161105.4683303451,
                 'sun_sky_luminance_ratio_apparent': 454.8369546713362,
                 'sun_sky_luminance_ratio_equivalent': 186905.930327285,
                 'sun_zenith_deg': 49.92040661309308,
                 'total_irradiance_horizontal': 97174.55192826713}}


@pytest.mark.parametrize("name", sorted(CASES))
def test_numbers_are_those_of_the_reference_merge(tmp_path, name):
    want = PINNED[name]
    got = summary(measure_case(name, tmp_path))
    for k in EXACT:
        assert got[k] == want[k], k
    for k in KEYS:
        assert got[k] == pytest.approx(want[k], rel=1e-5, abs=1e-12), k
    for k in ANGLES:
        assert got[k] == pytest.approx(want[k], abs=1e-4), k
    assert got["gap"] == pytest.approx(want["gap"], rel=1e-6, abs=1e-9)
    assert got["circle"] == pytest.approx(want["circle"], abs=1e-6)
    assert np.asarray(got["frames"]) == pytest.approx(np.asarray(want["frames"]), rel=1e-5, abs=1e-9)


def test_a_wrong_guess_of_the_longest_frame_changes_nothing(tmp_path, monkeypatch):
    # The frame decoded first (for the circle, while the others decode) is a guess from the
    # EXIF; when it is not the longest, the circle is found again on the longest one.
    from sunshade.app import skyraw

    monkeypatch.setattr(skyraw, "_longest_by_exif", lambda paths, req: len(paths) - 1)
    got = summary(measure_case("nd-bracket", tmp_path))
    want = PINNED["nd-bracket"]
    assert got["circle"] == pytest.approx(want["circle"], abs=1e-6)
    assert got["sun_sky_luminance_ratio"] == pytest.approx(want["sun_sky_luminance_ratio"], rel=1e-5)
    assert np.asarray(got["frames"]) == pytest.approx(np.asarray(want["frames"]), rel=1e-5, abs=1e-9)
