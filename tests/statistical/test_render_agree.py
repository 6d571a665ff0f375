"""Light tracer and path tracer agree on scenes both can render.

Each test renders one scene with both integrators (fixed seeds, independent streams) and
compares 4 x 4 image regions where both are known to 10 % (regions chosen by precision,
never by the difference). Each region's z pools its pixels' batch errors (>= 60 degrees of
freedom, nearly normal), so sum z^2 is nearly chi^2 with one degree of freedom per region:
the bound is 1.05 x its 99.9 % point (1.05 covers the t-distribution's E z^2 = nu/(nu-2)),
a false-alarm rate of about 1e-3 per test. Area lights are placed where no purely specular
chain (a mirror image in a dielectric surface), which only the path tracer renders, is seen.
"""

import math

import numpy as np
import pytest
from tests.helpers.render_scenes import block_z
from scipy import stats

from scatterlib.render import parse_scene, render
from scatterlib.render.integrators.light import refraction_point

CHROMATIC = {"m": {"sigma_s": [0.8, 0.5, 0.3], "sigma_a": [0.05, 0.1, 0.2], "g": [0.3, 0.5, 0.0]}}


def both(d, spp):
    out = {}
    for integ in ("path", "light"):
        d = dict(d, integrator={"type": integ})
        out[integ] = render(parse_scene(d), spp=spp)
        assert out[integ].attrs["nonfinite_paths"] == 0
    return out["path"], out["light"]


def check(a, b, min_regions):
    z = block_z(a, b)
    assert z.size >= min_regions, z.size      # enough of the image is well measured
    bound = 1.05 * stats.chi2.ppf(0.999, z.size)
    assert np.sum(z ** 2) < bound, (np.sum(z ** 2), z.size, np.round(z, 1))


def test_index_matched_sphere_over_floor_perspective():
    d = {"unit": "mfp",
         "camera": {"type": "perspective", "position": [0, -6, 4], "look_at": [0, 0, 0.5],
                    "up": [0, 0, 1], "fov": 40, "resolution": [8, 8], "seed": 11},
         "media": {"m": {"sigma_s": [2.0, 1.0, 0.5], "sigma_a": [0.05, 0.1, 0.2],
                         "g": [0.3, 0.5, 0.0]}},
         "shapes": [{"type": "sphere", "center": [0, 0, 1], "radius": 1.0, "interior": "m"},
                    {"type": "rectangle", "center": [0, 0, 0], "normal": [0, 0, 1],
                     "size": [8, 8], "bsdf": {"diffuse": [0.8, 0.6, 0.4]}}],
         "lights": [{"type": "sphere", "center": [2, -1, 4], "radius": 0.7, "radiance": 5.0}]}
    a, b = both(d, 1024)
    check(a, b, 30)


@pytest.mark.parametrize("camera", ["orthographic", "perspective"])
def test_dielectric_halfspace_through_the_refraction_point(camera):
    # the light tracer joins vertices to the camera through the flat ior-1.33 boundary by
    # solving for the refraction point (Fresnel, 1/n^2 and the Jacobian of refraction)
    cam = {"type": camera, "position": [0, -5, 3], "look_at": [0, 0, 0], "up": [0, 0, 1],
           "resolution": [8, 8], "seed": 12}
    cam.update({"width": 4.0} if camera == "orthographic" else {"fov": 50})
    d = {"unit": "mfp", "camera": cam, "media": CHROMATIC,
         "shapes": [{"type": "halfspace", "point": [0, 0, 0], "normal": [0, 0, 1],
                     "interior": "m", "boundary": {"ior": 1.33}}],
         "lights": [{"type": "rectangle", "center": [0, -6, 5], "normal": [0, 0.6, -0.8],
                     "size": [8, 8], "radiance": 2.0}]}
    a, b = both(d, 1024)
    check(a, b, 18)


def test_refraction_point_obeys_snell():
    # at the returned point, sin(theta_o) = n sin(theta_i) with the two legs reaching the
    # camera's and the vertex's foot points: phi(s) = 0 to 1e-12 in s (phi's conditioning
    # is bad only for grazing inside rays, so the test measures the error in s)
    rng = np.random.default_rng(3)
    for _ in range(2000):
        h, z, dl = rng.exponential(3) + 0.1, rng.exponential(2), rng.exponential(5) + 1e-3
        n = rng.choice([1.33, 1.5, 0.8, 1.0])
        r = refraction_point(h, z, dl, n)
        s = r / math.hypot(r, h)
        assert s < min(1.0, n)
        phi = h * s / math.sqrt(1 - s * s) + z * s / math.sqrt(n * n - s * s) - dl
        dphi = h / (1 - s * s) ** 1.5 + z * n * n / (n * n - s * s) ** 1.5
        assert abs(phi) / dphi < 1e-12, (h, z, dl, n, phi, dphi)
