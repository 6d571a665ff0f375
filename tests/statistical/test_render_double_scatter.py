"""Twice-scattered light: the model integrator's order 2 against the light tracer.

The model integrator gathers sigma_s (p * L_1) along each camera ray, the in-scattering of the
beam's once-scattered light (:func:`scatterlib.theory.single.inscatter_single_pencil`), which is
the light scattered exactly twice. In an infinite medium, and in any convex index-matched
container (the flight between two scatterings inside it stays inside it), that is exact: the
light tracer with ``max_scatter: 2`` must agree with the model's image of a field holding
nothing but this source (orders 1 and 2; a field defined here, the shipped lobe fields add
their lobe's in-scattering to it) within its errors.

Statistics as in test_render_single_scatter.py: each pixel's difference over the tracer's
error (16 batches) is Student-t with 15 degrees of freedom, mapped to the normal score of the
same tail probability; the sum of squares over the selected pixels must stay below the chi^2
1 - 1e-3 quantile (false-alarm rate 1e-3), and their total within 3 standard errors
(2.7e-3). Pixels: those with signal (the model's order 2 >= 1e-2 of its brightest pixel outside
the band), except the band
of two pixels round the beam's image (the pixels where the once-scattered light is nonzero,
dilated by two). There the twice-scattered light has a ridge (p * L_1 ~ 1/rho near the beam)
that the integrator's regular sub-pixel rays resolve only slowly (docs/render.md measures
it); the test prints the band's ratio, it does not test it.
"""

import copy
import math

import numpy as np
import pytest
from scipy import ndimage, stats

from scatterlib.lobes.field import local_frame
from scatterlib.render import parse_scene, render
from scatterlib.theory import beamfield
from scatterlib.theory.single import inscatter_single_pencil
from tests.helpers.render_scenes import pixel_chi2

pytestmark = pytest.mark.slow

CHI2_FALSE_ALARM = 1e-3
Z_TOTAL = 3.0
SIGNAL = 1e-2


class OrderTwoField(beamfield.BeamField):
    """No radiance of its own; in-scattering of the once-scattered light only: gathered along
    rays it is the light scattered exactly twice."""

    name = "order2"
    orders = "2+"
    inscatter_orders = "1+"

    def radiance(self, x, y, z, wx, wy, wz):
        return np.zeros(np.broadcast(x, y, z, wx, wy, wz).shape)

    def inscatter(self, x, y, z, wx, wy, wz):
        x, y, z, wx, wy, wz = np.broadcast_arrays(*(np.asarray(a, float)
                                                    for a in (x, y, z, wx, wy, wz)))
        rho, wr, _wphi = local_frame(x, y, wx, wy)
        return inscatter_single_pencil(rho, z, wr, wz, self.albedo, self.g)


MEDIUM = {"milk": {"sigma_s": 0.99, "sigma_a": 0.01, "g": 0.8}}
CASES = {
    # the report's half-space, seen obliquely from outside (the model_halfspace_beam scene)
    "halfspace": dict(
        camera={"type": "perspective", "position": [0, -8, 8], "look_at": [0, 0, -1],
                "up": [0, 0, 1], "fov": 50},
        shape={"type": "halfspace", "point": [0, 0, 0], "normal": [0, 0, 1], "interior": "milk"},
        beam={"type": "beam", "origin": [0, 0, 5], "direction": [0, 0, -1], "power": 1.0}),
    # a ball that the beam crosses obliquely, seen from outside (connections leave the ball;
    # a camera inside the medium gives the light tracer heavy-tailed splats near the lens)
    "ball": dict(
        camera={"type": "perspective", "position": [9, 0, 1.5], "look_at": [0, 0, 1.5],
                "up": [0, 0, 1], "fov": 40},
        shape={"type": "sphere", "center": [0, 0, 1.5], "radius": 3.0, "interior": "milk"},
        beam={"type": "beam", "origin": [0, -1.0, -3.0], "direction": [0.1, 0.3, 1.0],
              "power": 1.0}),
}


def scene(name, integrator, spp=65536, seed=7):
    c = CASES[name]
    return parse_scene({"unit": "mfp",
                        "camera": dict(c["camera"], resolution=[16, 16], spp=spp, seed=seed),
                        "media": copy.deepcopy(MEDIUM), "shapes": [c["shape"]],
                        "lights": [c["beam"]], "integrator": integrator})


@pytest.mark.parametrize("name", list(CASES))
def test_model_order_two_is_the_light_tracers(name, monkeypatch):
    monkeypatch.setitem(beamfield.FIELDS, "order2", OrderTwoField)
    model = render(scene(name, {"type": "model", "field": "order2", "gather": "ray",
                                "samples": 4})).image[..., 1]
    single = render(scene(name, {"type": "model", "field": "single", "gather": "ray",
                                 "samples": 4})).image[..., 1]
    lt = render(scene(name, {"type": "light", "max_scatter": 2}))
    im, er = lt.image[..., 1], lt.image_err[..., 1]
    band = ndimage.binary_dilation(single > 0, iterations=2)
    order2 = model - single
    sel = (order2 >= SIGNAL * order2[~band].max()) & ~band
    chi2, n, p = pixel_chi2(im[sel], er[sel], model[sel], lt.attrs["batches"] - 1)
    tot, tot_ref = float(im[sel].sum()), float(model[sel].sum())
    tot_err = math.sqrt(float(np.sum(er[sel] ** 2)))
    ratio_band = float(model[band].sum() / im[band].sum())
    print(name, dict(chi2=chi2, n=n, p=p, total_ratio=tot / tot_ref,
                     total_z=(tot - tot_ref) / tot_err, band_ratio=ratio_band))
    assert n >= 50
    assert tot_err / tot_ref < 0.01                 # the total is measured to 1 %
    assert chi2 < stats.chi2.isf(CHI2_FALSE_ALARM, n), (chi2, n)
    assert abs(tot - tot_ref) / tot_err < Z_TOTAL
