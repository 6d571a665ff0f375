"""This renderer against Mitsuba 3 (scalar_rgb) on the comparison scenes, region by region.

Mitsuba is an optional extra (scripts/setup.sh installs it): the comparisons skip where it is
absent, and fail instead under CI (conftest.skip_or_fail), which must have it.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from tests.conftest import skip_or_fail
from tests.helpers.render_scenes import Z_MAX, halfspace_scene

from scatterlib.errors import ScatterlibError
from scatterlib.render import load_scene, parse_scene, render
from scatterlib.render.compare import compare_regions
from scatterlib.render.mitsuba import check_convertible, render_mitsuba, scene_dict
from scatterlib.theory.hfunction import halfspace_albedo

SCENES = Path(__file__).resolve().parents[2] / "examples" / "scenes"
COMPARE = SCENES / "mitsuba"


@pytest.fixture
def mitsuba():
    try:
        import mitsuba  # noqa: F401
    except ImportError:
        skip_or_fail("Mitsuba 3 is not installed (pip install 'scatterlib[mitsuba]'; "
                     "scripts/setup.sh installs it)")
    return mitsuba


def test_refuses_what_mitsuba_cannot_express():
    base = {"unit": "mfp",
            "camera": {"type": "orthographic", "position": [0, 0, 5], "look_at": [0, 0, 0],
                       "up": [0, 1, 0], "width": 1.0, "resolution": [4, 4]},
            "shapes": [{"type": "halfspace", "point": [0, 0, 0], "normal": [0, 0, 1],
                        "interior": "m"}]}
    chroma_g = dict(base, media={"m": {"sigma_s": 1.0, "sigma_a": 0.1, "g": [0.1, 0.2, 0.3]}},
                    lights=[{"type": "environment", "radiance": 1.0}])
    with pytest.raises(ScatterlibError, match=r"media\.m: g differs between channels"):
        check_convertible(parse_scene(chroma_g))
    beam = dict(base, media={"m": {"sigma_s": 1.0, "sigma_a": 0.1}},
                lights=[{"type": "beam", "origin": [0, 0, 1], "direction": [0, 0, -1],
                         "power": 1.0}], integrator={"type": "light"})
    with pytest.raises(ScatterlibError, match=r"lights\[0\]: Mitsuba has no collimated beam"):
        check_convertible(parse_scene(beam))


def test_converts_every_example_scene_mitsuba_can_express(mitsuba, tmp_path):
    """Meshes (PLY with face normals), presets, two lights: each converted scene loads; the
    integrator is volpathmis exactly where a medium is chromatic."""
    import mitsuba as mi

    done = 0
    for f in sorted(SCENES.glob("*.yaml")) + sorted(COMPARE.glob("*.yaml")):
        scene = load_scene(f)
        try:
            check_convertible(scene)
        except ScatterlibError as exc:
            assert "beam" in str(exc) or "g differs" in str(exc), (f, exc)
            continue
        d = scene_dict(scene, spp=4, mesh_dir=tmp_path)
        chromatic = any(np.ptp(m.sigma_t) > 0 for m in scene.media.values())
        assert d["integrator"]["type"] == ("volpathmis" if chromatic else "volpath"), f
        mi.load_dict(d)
        done += 1
    assert done >= 6


# (scene file, blocks). The spp of each file keeps every compared region's relative error
# below 10 % in both renders at these sizes.
CASES = [("halfspace_hg.yaml", (4, 4)), ("sphere_matched.yaml", (4, 4)),
         ("sphere_dielectric.yaml", (4, 4)), ("box_skin.yaml", (4, 4))]


@pytest.mark.parametrize("name,blocks", CASES, ids=[c[0].removesuffix(".yaml") for c in CASES])
def test_agrees_with_mitsuba_region_by_region(mitsuba, name, blocks):
    """Per channel, chi^2 of the regions' normal scores below its 1 - 1e-3 / 3 quantile
    (compare_regions): false-alarm rate 1e-3 per scene (4e-3 for the four), fixed seeds
    (ours: the file's; Mitsuba: 8 runs, seeds 100-107)."""
    scene = load_scene(COMPARE / name)
    ours = render(scene)
    theirs = render_mitsuba(scene, runs=8, seed=100)
    cmp = compare_regions(ours, theirs, blocks=blocks, rel=0.1, false_alarm=1e-3)
    assert cmp.exact_equal, "regions without error differ"
    # most regions are compared (a scene that is mostly black compares nothing)
    assert np.all(cmp.n >= 0.5 * cmp.z[..., 0].size), (cmp.n, cmp.z.shape)
    assert np.all(cmp.chi2 <= cmp.threshold), (cmp.chi2, cmp.threshold, cmp.n)


def test_comparison_detects_a_small_change(mitsuba):
    """The same comparison on the half-space with Mitsuba's albedo lowered from 0.95 to 0.94
    (the image ~3 % darker) fails: the test above has the power to see such an error."""
    scene = load_scene(COMPARE / "halfspace_hg.yaml")
    other = load_scene(COMPARE / "halfspace_hg.yaml")
    other.media["m"].sigma_s = np.full(3, 0.94)
    other.media["m"].sigma_a = np.full(3, 0.06)
    cmp = compare_regions(render(scene), render_mitsuba(other, runs=8, seed=100), blocks=(4, 4))
    assert not np.any(cmp.chi2 <= cmp.threshold), (cmp.chi2, cmp.threshold)


def test_mitsuba_as_converted_matches_the_exact_chromatic_halfspace(mitsuba):
    """Chromatic index-matched half-space under a constant environment (volpathmis): every
    channel's image mean equals R(albedo_c, 1) (Chandrasekhar's H-function) within 4
    standard errors (false-alarm rate 6e-5 per channel). This guards the converter's
    Russian-roulette setting: Mitsuba's volpathmis with rr_depth 5 is 8 standard errors low
    here (scatterlib/render/mitsuba.py)."""
    albedo = [0.959, 0.838, 0.678]
    scene = halfspace_scene(albedo, spp=4096, sigma_t=[0.772, 1.05, 1.49])
    img = render_mitsuba(scene, runs=16, seed=7)
    assert scene_dict(scene)["integrator"]["type"] == "volpathmis"
    for c, a in enumerate(albedo):
        mean = img.image[..., c].mean()
        err = np.sqrt((img.image_err[..., c] ** 2).sum()) / img.image[..., c].size
        assert abs(mean - halfspace_albedo(a, 1.0)) < Z_MAX * err, (c, mean, err)
