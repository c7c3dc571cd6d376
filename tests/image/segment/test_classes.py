"""sunshade.image.segment.classes: lit and shadow classes against the known shadow map, and frames
with no shadow edge.
"""

from __future__ import annotations

import pytest

from sunshade.errors import RegionError
from sunshade.image.segment.core import segment
from tests.image.conftest import as_image, scene_image
from tests.image.segment.conftest import segment_pairs


@pytest.mark.parametrize("occluder,penumbra", [("blob", 8), ("pole", 20), ("edge", 40)])
def test_masks_match_the_known_shadow_map_away_from_the_penumbra(occluder, penumbra):
    from scipy import ndimage

    img, res = scene_image(17, occluder=occluder, size=(480, 360), penumbra_px=penumbra, noise="iso", iso=800)
    seg, _, _ = segment_pairs(img)
    vis = res.frame.sun_visibility.reshape(180, 2, 240, 2)
    partial = (vis.max(axis=(1, 3)) > 0) & (vis.min(axis=(1, 3)) < 1)
    away = ~ndimage.binary_dilation(partial, iterations=2)
    truth_shadow = vis.max(axis=(1, 3)) == 0
    det = seg.shadow & away
    ref = truth_shadow & away
    iou = (det & ref).sum() / (det | ref).sum()
    assert iou >= 0.95, iou
    lit_ref = ~truth_shadow & away
    lit_iou = (seg.lit & lit_ref).sum() / ((seg.lit & away) | lit_ref).sum()
    assert lit_iou >= 0.95, lit_iou


def _pair_frames(seed=0):
    from sunshade.synthetic.camera import get_camera
    from sunshade.synthetic.scene import SceneParams, render_pair

    cam = get_camera("canon-eos-5d-mark-ii")
    res = render_pair(SceneParams(size=(320, 240), albedo_gradient=0.3), cam, seed, noise="low")
    return (as_image(res.lit.mosaic, cam, res.lit.exposure, "all_lit.dng"),
            as_image(res.shadow.mosaic, cam, res.shadow.exposure, "all_shadow.dng"))


@pytest.mark.parametrize("which", ["lit", "shadow"])
def test_frames_without_a_shadow_edge_fail_clearly(which):

    lit, shadow = _pair_frames()
    img = lit if which == "lit" else shadow
    with pytest.raises(RegionError) as info:
        segment(img)
    msg = str(info.value)
    assert msg.startswith(f"all_{which}.dng: no shadow found automatically")
    assert "all lit or all shadow" in msg and "--" not in msg  # the flags are the app's to name
    assert info.value.exit_code == 5 and isinstance(info.value, ValueError)
