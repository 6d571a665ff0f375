"""Once-scattered light, exactly: the tracers with ``max_scatter`` against closed forms.

A beam in a homogeneous medium, rendered by the light tracer with ``max_scatter: 1``, is
exactly the once-scattered light of the beam, which ``beam_single`` integrates over every
pixel without sampling (docs/render.md, "Single scattering of a beam"; the closed form is
checked against a brute-force pixel integral, camera inside the medium, in
tests/unit/test_render_model.py). It is obtained here as the model integrator with
``field: single``. The cases: the camera inside a large index-matched sphere holding the beam
(the light tracer's camera connections run through the medium; orthographic and perspective)
and outside a small index-matched ball that the beam crosses (connections leave the ball).

Each case: the light tracer's image against the closed form pixel by pixel, with the
tracer's own ``image_err`` (16 batches, 15 degrees of freedom): each difference over its error
is Student-t with 15 degrees of freedom, mapped to the normal score of the same tail
probability; the sum of squares over the pixels with signal is then chi^2 with one degree of
freedom per pixel and must stay below its 1 - 1e-3 quantile (false-alarm rate 1e-3). Pixels
with signal: closed form >= 1e-2 of the brightest pixel, chosen by the closed form alone;
these get >= 200 effective photon hits per batch (measured as (value / err)^2 / 16; the
brightest ~2e4), so batch sums are close to normal. Then the image total (sum over all pixels) within 3 standard errors (false-alarm rate
2.7e-3): the total's variance is taken as the sum of the pixels' variances, an upper bound,
because with one vertex per photon the splats of one photon into two pixels are exclusive
(their covariance is -mu_p mu_q <= 0). And every pixel the beam's image does not cross must be
exactly 0 in both.

The path tracer's ``max_scatter`` is checked on the isotropic half-space under a constant
environment: once-scattered radiance at normal view (a/2)(1 - ln 2) exactly.
"""

import math

import numpy as np
import pytest
from scipy import stats

from scatterlib.render import parse_scene, render
from tests.helpers.render_scenes import pixel_chi2

CHI2_FALSE_ALARM = 1e-3
Z_TOTAL = 3.0           # |z| of the image total: false-alarm rate 2.7e-3 (normal)
SIGNAL = 1e-2           # pixels with signal: closed form >= SIGNAL x the brightest pixel
MEDIUM = {"m": {"sigma_s": 0.8, "sigma_a": 0.2, "g": 0.6}}

# camera inside a sphere of 50 mfp (the beam and every connection stay inside it), looking
# along -x at the beam from 2 mfp; the beam runs obliquely through the image (cut into
# pieces by the pixel edges) and away from the image plane (depth 2 -> 3 mfp over the view,
# so the connections' transmittance changes along it)
INSIDE = dict(shape={"type": "sphere", "center": [0, 0, 0], "radius": 50.0, "interior": "m"},
              beam={"type": "beam", "origin": [0, -1.5, 0], "direction": [-0.3, 0.8, 1.0],
                    "power": 1.0})
# camera 6 mfp outside a ball of radius 2 that the beam crosses from below
OUTSIDE = dict(shape={"type": "sphere", "center": [0, 0, 1.5], "radius": 2.0, "interior": "m"},
               beam={"type": "beam", "origin": [0, -1.0, -3.0], "direction": [0.1, 0.3, 1.0],
                     "power": 1.0})
CAMERAS = {
    "ortho_inside": ({"type": "orthographic", "position": [2, 0, 1.8], "look_at": [0, 0, 1.8],
                      "up": [0, 0, 1], "width": 4.0}, INSIDE),
    "persp_inside": ({"type": "perspective", "position": [2, 0, 1.8], "look_at": [0, 0, 1.8],
                      "up": [0, 0, 1], "fov": 90}, INSIDE),
    "ortho_outside": ({"type": "orthographic", "position": [6, 0, 1.5], "look_at": [0, 0, 1.5],
                       "up": [0, 0, 1], "width": 5.0}, OUTSIDE),
    "persp_outside": ({"type": "perspective", "position": [6, 0, 1.5], "look_at": [0, 0, 1.5],
                       "up": [0, 0, 1], "fov": 50}, OUTSIDE),
}


def beam_scene(name, integrator, spp=4096, seed=5):
    cam, geo = CAMERAS[name]
    return parse_scene({
        "unit": "mfp",
        "camera": dict(cam, resolution=[16, 16], spp=spp, seed=seed),
        "media": MEDIUM, "shapes": [geo["shape"]], "lights": [geo["beam"]],
        "integrator": integrator})


def compare_single(name, break_note=""):
    """The light tracer's max_scatter = 1 image of case ``name`` against the closed form:
    returns (chi2, n, p, total ratio, total z); asserts nothing."""
    exact = render(beam_scene(name, {"type": "model", "field": "single"})).image[..., 1]
    lt = render(beam_scene(name, {"type": "light", "max_scatter": 1}))
    assert lt.attrs["nonfinite_paths"] == 0 and lt.attrs["truncated_paths"] == 0
    im, er = lt.image[..., 1], lt.image_err[..., 1]
    sel = exact >= SIGNAL * exact.max()
    chi2, n, p = pixel_chi2(im[sel], er[sel], exact[sel], lt.attrs["batches"] - 1)
    tot, tot_ref = float(im.sum()), float(exact.sum())
    tot_err = math.sqrt(float(np.sum(er ** 2)))
    return dict(chi2=chi2, n=n, p=p, ratio=tot / tot_ref, z=(tot - tot_ref) / tot_err,
                rel_err=tot_err / tot_ref, dark_ok=bool(np.all(im[exact == 0] == 0)))


@pytest.mark.parametrize("name", list(CAMERAS))
def test_light_tracer_single_scattering_of_a_beam_is_exact(name):
    r = compare_single(name)
    print(name, r)
    assert r["n"] >= 12, r                       # the beam crosses many pixels
    assert r["rel_err"] < 0.01, r                # and the total is measured to 1 %
    assert r["dark_ok"], r                       # no light off the beam's image
    assert r["chi2"] < stats.chi2.isf(CHI2_FALSE_ALARM, r["n"]), r
    assert abs(r["z"]) < Z_TOTAL, r


def test_path_tracer_single_scattering_of_a_halfspace():
    """Isotropic index-matched half-space, albedo a, constant environment 1, orthographic
    camera along the normal: the once-scattered radiance is
    (a / 4 pi) int_{2 pi} mu0 / (1 + mu0) dOmega0 = (a / 2)(1 - ln 2) in every pixel, and
    nothing reaches the camera unscattered (max_scatter 0 gives a black image)."""
    a = 0.9
    d = {"unit": "mfp",
         "camera": {"type": "orthographic", "position": [0, 0, 5], "look_at": [0, 0, 0],
                    "up": [0, 1, 0], "width": 1.0, "resolution": [8, 8], "spp": 2048,
                    "seed": 4},
         "media": {"m": {"sigma_s": a, "sigma_a": 1 - a, "g": 0.0}},
         "shapes": [{"type": "halfspace", "point": [0, 0, 0], "normal": [0, 0, 1],
                     "interior": "m"}],
         "lights": [{"type": "environment", "radiance": 1.0}],
         "integrator": {"type": "path", "max_scatter": 1}}
    img = render(parse_scene(d))
    exact = a / 2 * (1 - math.log(2))
    v, e = img.image[..., 0], img.image_err[..., 0]
    m, em = float(v.mean()), math.sqrt(float(np.sum(e ** 2))) / v.size
    assert abs(m - exact) < Z_TOTAL * em and em < 5e-3 * exact, (m, em, exact)
    chi2, n, p = pixel_chi2(v, e, exact, img.attrs["batches"] - 1)
    assert p > CHI2_FALSE_ALARM, (chi2, n, p)
    d["integrator"] = {"type": "path", "max_scatter": 0}
    assert np.all(render(parse_scene(d), spp=64).image == 0)
