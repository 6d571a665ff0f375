"""The model integrator: scene checks, the once-scattered line kernel against a brute-force
pixel integral, the diffusion field's ray gathering against adaptive quadrature, and the
ray-gathered against the point-read diffusion field. All deterministic (no random numbers)."""

import copy
import math
import os

import numpy as np
import pytest
import yaml
from scipy import integrate

from scatterlib.cli import main
from scatterlib.phase import hg_pdf
from scatterlib.render import parse_scene, render
from scatterlib.render.integrators.model import beam_frame
from scatterlib.theory.beamfield import DiffusionField, NoField, make_field

FOG = {
    "unit": "mfp",
    "camera": {"type": "perspective", "position": [3, 0, 2], "look_at": [0, 0, 2],
               "up": [0, 0, 1], "fov": 20, "resolution": [5, 5]},
    "media": {"m": {"sigma_s": 0.9, "sigma_a": 0.1, "g": 0.6}},
    "shapes": [{"type": "sphere", "center": [0, 0, 0], "radius": 50, "interior": "m"}],
    "lights": [{"type": "beam", "origin": [0, 0, 0], "direction": [0.05, 0.1, 1.0], "power": 1.0}],
    "integrator": {"type": "model", "field": "single"},
}


def scene_with(**changes):
    d = copy.deepcopy(FOG)
    for k, v in changes.items():
        d[k] = v
    return d


BAD = [
    (scene_with(lights=[{"type": "spot", "position": [0, 0, 0], "direction": [0, 0, 1],
                         "power": 1}]), "lights[0]: the model integrator renders beams only"),
    (scene_with(shapes=FOG["shapes"] + [{"type": "sphere", "center": [0, 0, 100], "radius": 1,
                                          "interior": "m"}]),
     "shapes: the model integrator needs exactly one medium container, got 2"),
    (scene_with(shapes=[dict(FOG["shapes"][0], boundary={"ior": 1.33})]),
     "shapes[0].boundary.ior: the model integrator needs an index-matched boundary"),
    (scene_with(media={"m": FOG["media"]["m"], "n": {"sigma_s": 1, "sigma_a": 0}}),
     "media.n: the model integrator renders one medium"),
    (scene_with(shapes=FOG["shapes"] + [{"type": "rectangle", "center": [0, 0, -3],
                                          "normal": [0, 0, 1], "size": [1, 1],
                                          "bsdf": {"diffuse": 0.5}}]),
     "shapes[1] (rectangle): the model integrator renders one homogeneous medium alone"),
    (scene_with(integrator={"type": "model", "field": "grosjan"}),
     "integrator.field: unknown field 'grosjan'; known: de, diffusion, grosjean, sg, single"),
    (scene_with(integrator={"type": "model", "gather": "line"}),
     "integrator.gather: unknown gather 'line'"),
    (scene_with(integrator={"type": "model", "rr_depth": 3}), "integrator.rr_depth: unknown key"),
    (scene_with(media={"m": {"sigma_s": 1.0, "sigma_a": 0.0, "g": 0.5}},
                integrator={"type": "model", "field": "diffusion"}),
     "media.m: the diffusion field needs albedo < 1"),
    (scene_with(media={"m": {"sigma_s": 1.0, "sigma_a": 0.0, "g": 0.5}},
                integrator={"type": "model", "field": "grosjean"}),
     "media.m: the grosjean field needs albedo < 1"),
    (scene_with(camera=dict(FOG["camera"], position=[0, 0, 80], look_at=[0, 0, 0],
                            up=[0, 1, 0]),
                integrator={"type": "model", "gather": "point"}),
     "integrator.gather: 'point' reads the field at the camera"),
]


@pytest.mark.parametrize("data, message", BAD, ids=[m.split(":")[0] for _, m in BAD])
def test_model_scene_errors_one_line(tmp_path, capsys, data, message):
    scene = tmp_path / "scene.yaml"
    scene.write_text(yaml.safe_dump(data))
    status = main(["render", str(scene), "-o", str(tmp_path / "o.h5"), "--quiet"])
    err = capsys.readouterr().err
    assert status == 2
    assert len(err.strip().splitlines()) == 1, err
    assert err.startswith(f"scatterlib: error: {scene}: "), err
    assert message in err, err
    assert sorted(os.listdir(tmp_path)) == ["scene.yaml"]


def test_camera_inside_medium_only_for_the_light_tracer():
    """The light tracer may have the camera and a beam inside an index-matched container; the
    path tracer may not (it would need camera rays starting in a medium)."""
    d = scene_with(integrator={"type": "light"})
    parse_scene(d)
    d["lights"] = [{"type": "environment", "radiance": 1.0}]
    d["integrator"] = {"type": "auto"}
    with pytest.raises(Exception, match="camera.position: inside shapes"):
        parse_scene(d)


def test_fields_interface():
    f = make_field("diffusion", 0.9, 0.6)
    assert isinstance(f, DiffusionField) and f.orders == "1+"
    assert isinstance(make_field("single", 0.9, 0.6), NoField)
    x = np.array([[0.5], [1.0]])
    w = np.array([0.0, 0.6, 0.8])
    L = f.radiance(x, 0.2, 2.0, w[0], w[1], w[2])
    assert L.shape == (2, 1)
    # P1 radiance: its integral over directions is the diffusion fluence, and the
    # phase-weighted field keeps the isotropic part and multiplies the flux part by g
    from scatterlib.theory.pencil import fluence_pencil_diffusion

    mu, wmu = np.polynomial.legendre.leggauss(8)
    ph = np.linspace(0, 2 * np.pi, 16, endpoint=False)
    M, P = np.meshgrid(mu, ph, indexing="ij")
    s = np.sqrt(1 - M * M)
    wx, wy, wz = s * np.cos(P), s * np.sin(P), M
    tot = np.sum(f.radiance(0.7, 0.1, 1.3, wx, wy, wz) * wmu[:, None]) * (2 * np.pi / 16)
    assert tot == pytest.approx(float(fluence_pencil_diffusion(math.hypot(0.7, 0.1), 1.3, 0.9,
                                                               0.6)), rel=1e-12)
    iso = f.radiance(0.7, 0.1, 1.3, 0, 0, 1) + f.radiance(0.7, 0.1, 1.3, 0, 0, -1)
    assert (f.inscatter(0.7, 0.1, 1.3, 0, 0, 1) - iso / 2) == pytest.approx(
        0.6 * (f.radiance(0.7, 0.1, 1.3, 0, 0, 1) - iso / 2), rel=1e-12)


def _image_plane(cam):
    W, H = cam.resolution
    hw = math.tan(math.radians(cam.fov) / 2) if cam.type == "perspective" else cam.width / 2
    return hw, hw * H / W


def brute_single_pixel(scene, ix, iy, eps=2e-3, n_along=3000, n_across=121):
    """Once-scattered light of the beam in pixel (ix, iy), integrated over the pixel's rays:
    the beam as a Gaussian tube of width eps, the ray integral by Gauss-Legendre around the
    closest approach, the pixel by a midpoint rule in coordinates along and across the beam's
    image (only the band of +- 7 tube widths across it carries light). Independent of the
    model integrator's line kernel (which integrates along the beam)."""
    cam = scene.camera
    med = scene.media["m"]
    ss, st, g = float(med.sigma_s[1]), float(med.sigma_t[1]), float(med.g[1])
    b = scene.lights[0].params["origin"]
    e = scene.lights[0].params["direction"]
    W, H = cam.resolution
    hw, hh = _image_plane(cam)
    persp = cam.type == "perspective"

    def project(p):
        q = p - cam.position
        u, v, dep = q @ cam.right, q @ cam.true_up, q @ cam.forward
        return (np.array([u / dep, v / dep]), dep) if persp else (np.array([u, v]), dep)

    (p0, d0), (p1, _d1) = project(b + 1.0 * e), project(b + 3.0 * e)
    a_hat = (p1 - p0) / np.linalg.norm(p1 - p0)
    c_hat = np.array([-a_hat[1], a_hat[0]])
    u0, u1 = hw * (2 * ix / W - 1), hw * (2 * (ix + 1) / W - 1)
    v1, v0 = hh * (1 - 2 * iy / H), hh * (1 - 2 * (iy + 1) / H)
    corners = np.array([[u0, v0], [u0, v1], [u1, v0], [u1, v1]])
    along = (corners - p0) @ a_hat
    sig_c = eps / d0 if persp else eps
    a = np.linspace(along.min(), along.max(), n_along + 1)
    a = 0.5 * (a[1:] + a[:-1])
    c = np.linspace(-7 * sig_c * 1.5, 7 * sig_c * 1.5, n_across + 1)
    c = 0.5 * (c[1:] + c[:-1])
    A, C = np.meshgrid(a, c, indexing="ij")
    uv = p0 + A[..., None] * a_hat + C[..., None] * c_hat
    inside = (uv[..., 0] >= u0) & (uv[..., 0] < u1) & (uv[..., 1] >= v0) & (uv[..., 1] < v1)
    uv = uv[inside]
    if persp:
        d = cam.forward + uv[:, :1] * cam.right + uv[:, 1:] * cam.true_up
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        o = np.broadcast_to(cam.position, d.shape)
    else:
        o = cam.position + uv[:, :1] * cam.right + uv[:, 1:] * cam.true_up
        d = np.broadcast_to(cam.forward, o.shape)
    w0 = o - b
    de = d @ e
    tc = (np.einsum("ij,ij->i", -w0, d) + de * (w0 @ e)) / (1 - de * de)
    half = 8 * eps / np.sqrt(1 - de * de)
    xg, wg = np.polynomial.legendre.leggauss(32)
    t = tc[:, None] + half[:, None] * xg[None, :]
    x = o[:, None, :] + t[..., None] * d[:, None, :]
    s = (x - b) @ e
    r2 = np.sum((x - b - s[..., None] * e) ** 2, axis=-1)
    tube = np.exp(-r2 / (2 * eps * eps)) / (2 * np.pi * eps * eps) * (s > 0)
    mu = -de
    Lr = np.sum(half[:, None] * wg * ss * hg_pdf(mu, g)[:, None] * np.exp(-st * (t + s)) * tube,
                axis=1)
    da = a[1] - a[0]
    dc = c[1] - c[0]
    apix = (2 * hw / W) ** 2
    return float(np.sum(Lr) * da * dc / apix)


@pytest.mark.parametrize("camera", ["perspective", "orthographic"])
def test_single_scattering_line_kernel_against_brute_force(camera):
    d = scene_with()
    if camera == "orthographic":
        d["camera"] = {"type": "orthographic", "position": [3, 0, 2], "look_at": [0, 0, 2],
                       "up": [0, 0, 1], "width": 1.0, "resolution": [5, 5]}
    sc = parse_scene(d)
    img = render(sc).image[..., 1]
    lit = np.argwhere(img > 0.05 * img.max())
    assert len(lit) >= 3                   # the beam crosses several pixels
    for iy, ix in lit[:4]:
        ref = brute_single_pixel(sc, int(ix), int(iy))
        # the brute force's own error: midpoint rule along the beam's image with an
        # indicator of the pixel (<= 1 step of 3000 at each end: ~1e-3 of the length)
        # and the tube's width eps (O(eps^2)); 3e-3 covers both
        assert img[iy, ix] == pytest.approx(ref, rel=3e-3), (ix, iy)


def _gather_quad(sc, ix, iy):
    """Adaptive quadrature (scipy) of the diffusion field's in-scattering along the centre
    ray of pixel (ix, iy), camera inside the sphere of radius R (exact exit distance)."""
    cam = sc.camera
    med = sc.media["m"]
    st, alb, g = float(med.sigma_t[1]), float(med.albedo[1]), float(med.g[1])
    b = sc.lights[0].params["origin"]
    e = sc.lights[0].params["direction"]
    fr = beam_frame(e)
    W, H = cam.resolution
    hw, hh = _image_plane(cam)
    u, v = hw * (2 * (ix + 0.5) / W - 1), hh * (1 - 2 * (iy + 0.5) / H)
    d = cam.forward + u * cam.right + v * cam.true_up
    d /= np.linalg.norm(d)
    o = cam.position
    R = sc.shapes[0].params["radius"]
    bq = o @ d
    t_out = -bq + math.sqrt(bq * bq - (o @ o - R * R))
    f = DiffusionField(alb, g)
    wd = -(fr @ d)

    def integrand(t):
        q = st * (fr @ (o + t * d - b))
        return alb * st ** 3 * math.exp(-st * t) * float(f.inscatter(*q, *wd))

    src = b + e / (1 - alb * g) / st                     # the diffusion source point
    tcs = float((src - o) @ d)
    val, _err = integrate.quad(integrand, 0, min(t_out, 40 / st), points=[tcs], limit=400,
                               epsabs=0, epsrel=1e-10)
    return val


def test_diffusion_gather_against_adaptive_quadrature():
    """The rendered diffusion part (field diffusion minus field single) of each pixel equals
    scipy's adaptive quadrature of the same integral along the pixel's centre ray."""
    d = scene_with(camera={"type": "perspective", "position": [2.5, 1.0, 3.0],
                           "look_at": [0, 0, 1.5], "up": [0, 0, 1], "fov": 60,
                           "resolution": [4, 3]})
    d["media"] = {"m": {"sigma_s": 1.9, "sigma_a": 0.1, "g": 0.7}}       # sigma_t = 2
    d["integrator"] = {"type": "model", "field": "diffusion", "samples": 1, "nodes": 24}
    full = render(parse_scene(d)).image[..., 1]
    d["integrator"] = dict(d["integrator"], field="single")
    single = render(parse_scene(d)).image[..., 1]
    sc = parse_scene(d)
    for iy in range(3):
        for ix in range(4):
            ref = _gather_quad(sc, ix, iy)
            # 24 Gauss-Legendre nodes per side of the closest approach in the sinh map:
            # measured 1e-7 relative against 48 nodes; 1e-5 leaves room
            assert full[iy, ix] - single[iy, ix] == pytest.approx(ref, rel=1e-5), (ix, iy)


def _ray_over_point(dist, alb, g):
    """Gathered over point-read diffusion pixel, camera at ``dist`` from the diffusion
    source, perpendicular to the beam, looking at the source (2 x 2 pixels, fov 2 deg)."""
    zs = 1 / (1 - alb * g)
    d = scene_with(camera={"type": "perspective", "position": [dist, 0.0, zs],
                           "look_at": [0, 0, zs], "up": [0, 0, 1], "fov": 2,
                           "resolution": [2, 2]})
    d["media"] = {"m": {"sigma_s": alb, "sigma_a": 1 - alb, "g": g}}
    d["shapes"][0]["radius"] = 200
    d["lights"][0]["direction"] = [0, 0, 1]
    d["integrator"] = {"type": "model", "field": "diffusion", "gather": "ray"}
    ray = render(parse_scene(d)).image[..., 1]
    d["integrator"] = {"type": "model", "field": "diffusion", "gather": "point"}
    point = render(parse_scene(d)).image[..., 1]
    return float(np.mean(ray / point))


def test_ray_gather_and_point_read_agree_far_from_the_source():
    """Inside the infinite medium, gathering the diffusion field along the ray (its
    in-scattering, plus the exact single scattering) and reading its radiance at the camera
    both give the pixel. Diffusion is not an exact solution of transport, so they differ by
    its own inconsistency. Looking straight at the source from far away, the field along the
    ray is a plane wave e^{-k s} with k -> kappa = sqrt(sigma_a / D) (D = 1/(3 sigma_t')),
    for which the ray integral is closed form:
    gather / point = albedo (1 + 3 g D kappa) / ((1 - kappa) (1 + 3 D kappa));
    at finite distance R the spherical wave's 1/R adds O(1/R) to k. So the ratio must
    approach that limit as R grows, its deviation falling at least like 1/R (a factor 2
    from R = 20 to 40 mfp; measured: 1.0626 and 1.0340 against the limit 1.0157: deviations
    0.047 and 0.018)."""
    alb, g = 0.99, 0.8
    D = 1 / (3 * (1 - alb * g))
    kappa = math.sqrt((1 - alb) / D)
    limit = alb * (1 + 3 * g * D * kappa) / ((1 - kappa) * (1 + 3 * D * kappa))
    r20, r40 = _ray_over_point(20.0, alb, g), _ray_over_point(40.0, alb, g)
    dev20, dev40 = abs(r20 - limit), abs(r40 - limit)
    assert dev40 < 0.5 * dev20, (r20, r40, limit)


def test_band_pixels_are_the_beams_image_and_its_neighbours():
    from scatterlib.render.integrators.model import BAND_WIDTH, band_pixels

    W, H = 7, 5
    single = np.zeros((W * H, 3))
    single[2 * W + 3, 1] = 1.0                       # one lit pixel (ix 3, iy 2), green only
    got = set(band_pixels(single, W, H).tolist())
    want = {iy * W + ix for iy in range(2 - BAND_WIDTH, 3 + BAND_WIDTH)
            for ix in range(3 - BAND_WIDTH, 4 + BAND_WIDTH)}
    assert got == want
    assert band_pixels(np.zeros((W * H, 3)), W, H).size == 0
