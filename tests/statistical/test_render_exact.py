"""The renderer against exact transport results (H-function, adding-doubling, Chandrasekhar).

Every test renders with a fixed seed and compares an image mean (|z| < 4, false-alarm rate
6e-5 per comparison: errors pool many pixels' batch errors, z is nearly normal) or the
pixels one by one (sum of z^2 below the bound of ``pixel_chi2_bound``, rate < 1e-4).
"""

import math
import os
from pathlib import Path

import numpy as np
import pytest
from tests.helpers.render_scenes import Z_MAX, halfspace_scene, image_mean, pixel_chi2_bound

from scatterlib.render import load_scene, parse_scene, render
from scatterlib.theory.hfunction import h_function, halfspace_albedo

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "scenes" / "halfspace_env.yaml"


def test_example_scene_every_pixel_is_the_halfspace_albedo():
    # The scene file exactly as in the docs: albedo 0.9, g = 0, index-matched, orthographic
    # camera straight down, environment 1: every pixel's expectation is R(1) = 0.414947479.
    img = render(load_scene(EXAMPLE))
    exact = halfspace_albedo(0.9, 1.0)
    assert img.image.shape == (8, 8, 3) and img.attrs["spp"] == 4096
    assert img.attrs["nonfinite_paths"] == 0 and img.attrs["truncated_paths"] == 0
    m, e = image_mean(img)
    assert abs(m - exact) < Z_MAX * e, (m, e, exact)
    assert e < 1e-3                                    # the stated precision is reached
    z = (img.image[..., 0] - exact) / img.image_err[..., 0]
    assert np.sum(z ** 2) < pixel_chi2_bound(64), np.sum(z ** 2)
    assert np.array_equal(img.image[..., 0], img.image[..., 2])   # grey medium, grey image


@pytest.mark.parametrize("albedo, mu", [(0.5, 1.0), (0.99, 1.0), (0.5, 0.5), (0.9, 0.5),
                                        (0.99, 0.5)])
def test_halfspace_albedo_against_h_function(albedo, mu):
    img = render(halfspace_scene(albedo, mu=mu, spp=1024, seed=2))
    m, e = image_mean(img)
    exact = halfspace_albedo(albedo, mu)
    assert abs(m - exact) < Z_MAX * e, (m, e, exact)
    assert e < 0.005 * exact


def test_chromatic_medium_each_channel_its_own_albedo():
    # sigma_t = (1, 2, 0.1) and albedo = (0.5, 0.9, 0.99): the half-space's reflectance depends
    # on the albedo alone, so channel c must give R(albedo_c). Spectral MIS samples distances
    # with one channel's sigma_t; colour noise would show as errors far above a grey render's.
    albedo = np.array([0.5, 0.9, 0.99])
    img = render(halfspace_scene(albedo, sigma_t=np.array([1.0, 2.0, 0.1]), spp=1024, seed=3))
    for c in range(3):
        m, e = image_mean(img, c)
        exact = halfspace_albedo(albedo[c], 1.0)
        assert abs(m - exact) < Z_MAX * e, (c, m, e, exact)
        assert e < 0.01 * exact, (c, e)


def iad_reflectance(a, b, g, n, quad=(20, 24)):
    """Adding-doubling (Prahl's iadpython): collimated normal incidence total reflection and
    transmission (specular and unscattered parts included) and their quadrature uncertainty
    (difference between two quadrature orders)."""
    if os.environ.get("CI"):
        import iadpython as iad          # installed by scripts/setup.sh: never skipped in CI
    else:
        iad = pytest.importorskip("iadpython", reason="iadpython (test extra) not installed")
    r = [iad.Sample(a=a, b=b, g=g, n=n, n_above=1.0, n_below=1.0, quad_pts=q).rt()[:2]
         for q in quad]
    (r1, t1), (r2, t2) = r
    return float(r2), float(t2), abs(float(r2 - r1)), abs(float(t2 - t1))


def test_hg_halfspace_against_adding_doubling():
    ref, _, dq, _ = iad_reflectance(0.9, 200.0, 0.5, 1.0)
    img = render(halfspace_scene(0.9, g=0.5, spp=1024, seed=4))
    m, e = image_mean(img)
    assert abs(m - ref) < Z_MAX * math.hypot(e, dq), (m, e, ref)


def test_dielectric_halfspace_against_adding_doubling():
    # ior 1.33: exact Fresnel, refraction and total internal reflection at the boundary
    ref, _, dq, _ = iad_reflectance(0.9, 200.0, 0.0, 1.33)
    img = render(halfspace_scene(0.9, ior=1.33, spp=1024, seed=5))
    m, e = image_mean(img)
    assert abs(m - ref) < Z_MAX * math.hypot(e, dq), (m, e, ref, dq)


def slab_scene(side, spp):
    """Slab 2 mfp thick (albedo 0.9, g 0.5, ior 1.4) under environment 1; a black floor
    behind the camera's far side keeps only reflection (side 'R': camera above) or only
    transmission (side 'T': camera below, black plane behind the camera)."""
    up = side == "R"
    z_cam = 5.0 if up else -7.0
    z_black = -20.0 if up else -12.0
    d = {"unit": "mfp",
         "camera": {"type": "orthographic", "position": [0, 0, z_cam], "look_at": [0, 0, -1],
                    "up": [0, 1, 0], "width": 1.0, "resolution": [8, 8], "spp": spp, "seed": 6},
         "media": {"m": {"sigma_s": 0.9, "sigma_a": 0.1, "g": 0.5}},
         "shapes": [{"type": "slab", "point": [0, 0, 0], "normal": [0, 0, 1], "thickness": 2.0,
                     "interior": "m", "boundary": {"ior": 1.4}},
                    {"type": "rectangle", "center": [0, 0, z_black], "normal": [0, 0, 1],
                     "size": [1e4, 1e4], "bsdf": {"diffuse": 0.0}}],
         "lights": [{"type": "environment", "radiance": 1.0}],
         "integrator": {"type": "path"}}
    return parse_scene(d)


@pytest.mark.parametrize("side", ["R", "T"])
def test_slab_reflection_and_transmission_against_adding_doubling(side):
    # By reciprocity the pixel seen from direction mu under a constant environment on one
    # side only is the slab's total reflection (or transmission) of a collimated beam at mu.
    R, T, dR, dT = iad_reflectance(0.9, 2.0, 0.5, 1.4)
    ref, dq = (R, dR) if side == "R" else (T, dT)
    img = render(slab_scene(side, 1024))
    m, e = image_mean(img)
    assert abs(m - ref) < Z_MAX * math.hypot(e, dq), (side, m, e, ref)


@pytest.mark.parametrize("mu", [1.0, 0.5])
def test_beam_halo_total_against_chandrasekhar(mu):
    # A beam of power 1 at normal incidence on an index-matched isotropic half-space: the
    # reflected radiance towards mu, integrated over the surface, is (a / 4 pi) mu H(mu) H(1)
    # / (mu + 1) (Chandrasekhar 1960, the diffuse reflection function). The orthographic
    # camera's image sum times the pixel area is that integral (the halo beyond 20 mfp is
    # below 1e-5 of it). Light tracer: the beam is a delta light.
    a, width, n = 0.9, 40.0, 32
    th = math.acos(mu)
    d = {"unit": "mfp",
         "camera": {"type": "orthographic", "position": [0, 20 * math.sin(th), 20 * math.cos(th)],
                    "look_at": [0, 0, 0], "up": [0, 1, 0] if mu == 1 else [0, 0, 1],
                    "width": width, "resolution": [n, n], "spp": 64, "seed": 7},
         "media": {"m": {"sigma_s": a, "sigma_a": 1 - a}},
         "shapes": [{"type": "halfspace", "point": [0, 0, 0], "normal": [0, 0, 1], "interior": "m"}],
         "lights": [{"type": "beam", "origin": [0, 0, 10], "direction": [0, 0, -1], "power": 1.0}]}
    img = render(parse_scene(d))
    apix = (width / n) ** 2
    total = img.image[..., 1].sum() * apix
    err = math.sqrt((img.image_err[..., 1] ** 2).sum()) * apix
    exact = a / (4 * math.pi) * mu * h_function(a, mu) * h_function(a, 1.0) / (mu + 1.0)
    assert abs(total - exact) < Z_MAX * err, (total, err, exact)
    assert err < 0.01 * exact


def test_russian_roulette_is_unbiased():
    # Roulette from the first event vs from the 200th (albedo 0.9: 0.9^200 < 1e-9, i.e. no
    # roulette at all in practice): same expectation; independent seeds.
    a = render(halfspace_scene(0.9, spp=512, seed=8, rr_depth=1))
    b = render(halfspace_scene(0.9, spp=512, seed=9, rr_depth=200))
    (ma, ea), (mb, eb) = image_mean(a), image_mean(b)
    assert abs(ma - mb) < Z_MAX * math.hypot(ea, eb), (ma, ea, mb, eb)
    exact = halfspace_albedo(0.9, 1.0)
    assert abs(ma - exact) < Z_MAX * ea
    assert a.attrs["scattering_events"] < b.attrs["scattering_events"]   # roulette did act


def test_dense_milk_sphere_stays_finite():
    # A 2 cm sphere of regular milk (ior 1.33) is ~400 mfp across with albedo 0.9999: paths
    # scatter hundreds to thousands of times. Nothing may overflow, turn NaN or be cut off.
    scene = load_scene(EXAMPLE.with_name("sphere_milk.yaml"))
    scene.camera.resolution = (6, 4)
    img = render(scene, spp=4)
    a = img.attrs
    assert a["nonfinite_paths"] == 0 and a["truncated_paths"] == 0
    assert np.all(np.isfinite(img.image)) and np.all(np.isfinite(img.image_err))
    assert a["scattering_events"] / a["paths"] > 100
