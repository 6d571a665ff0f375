"""The lobe model as the renderer's beam field (scatterlib.lobes.field, ``field: sg | de``):
the beam frame -> the model's cylindrical frame, the registry, scene parsing of ``field`` and
``model``, the refusals (a field without in-scattering gathered along rays, a medium outside
the model, a missing model), the in-scattering (p * (L_1 + L_lobe)), and the model
integrator's image built from it. On a small synthetic model (random smooth deviations
from the diffusion limit), saved to tmp_path where a scene file needs it."""

from __future__ import annotations

import copy
import math
import os

import numpy as np
import pytest
import yaml

from scatterlib.cli import main
from scatterlib.lobes import lobemodel as LM
from scatterlib.lobes.field import DEField, LobeField, SGField
from scatterlib.render import load_scene, parse_scene, render
from scatterlib.theory.beamfield import TheoryParameterError, make_field
from tests.helpers.lobe_model import synthetic_model as make_synthetic

G = np.array([0.0, 0.5, 0.9])
ALBEDO = np.array([0.5, 0.9, 0.99])
RHO_T = np.arange(6) * 0.6 + 0.2
Z_T = np.arange(10) * 0.8 - 1.0


def synthetic_model(seed=5, amplitude=0.3):
    """A model with random deviations from the diffusion limit at every node (in memory)."""
    return make_synthetic(G, ALBEDO, RHO_T, Z_T, seed, amplitude)


@pytest.fixture(scope="module")
def model():
    return synthetic_model()


@pytest.fixture()
def model_file(tmp_path):
    path = tmp_path / "lobes.h5"
    synthetic_model().save(str(path))
    return path


@pytest.mark.parametrize("lobe", LM.MODELS)
def test_field_radiance_is_the_models(model, lobe):
    """At random points (y != 0, on the axis, behind the source) and directions, the field's
    radiance is LobeModel.radiance at rho = |(x, y)| with theta from +z and phi measured from
    rho-hat: phi = atan2(wy, wx) - atan2(y, x), a computation by angles independent of the
    field's projections (on the axis atan2(0, 0) = 0: rho-hat = x-hat, the field's choice)."""
    rng = np.random.default_rng(11)
    n = 400
    x = rng.uniform(-4, 4, n)
    y = rng.uniform(-4, 4, n)
    z = rng.uniform(-3, 8, n)
    x[:40], y[:40] = 0.0, 0.0                       # on the axis
    y[40:60] = 0.0                                  # in the xz-plane, both sides
    w = rng.standard_normal((n, 3))
    w /= np.linalg.norm(w, axis=1, keepdims=True)
    g, albedo = 0.6, 0.93
    fld = make_field(lobe, albedo, g, model=model)
    assert isinstance(fld, LobeField) and fld.orders == "2+" and fld.name == lobe
    got = fld.radiance(x, y, z, w[:, 0], w[:, 1], w[:, 2])
    theta = np.arccos(np.clip(w[:, 2], -1, 1))
    phi = np.arctan2(w[:, 1], w[:, 0]) - np.arctan2(y, x)
    want = model.radiance(np.hypot(x, y), z, theta, phi, g, albedo, lobe)
    assert np.all(np.isfinite(got)) and np.all(got > 0)
    np.testing.assert_allclose(got, want, rtol=1e-10)
    # rotating point and direction together about the beam changes nothing
    a = 0.7
    c, s = math.cos(a), math.sin(a)
    rot = fld.radiance(c * x - s * y, s * x + c * y, z, c * w[:, 0] - s * w[:, 1],
                       s * w[:, 0] + c * w[:, 1], w[:, 2])
    np.testing.assert_allclose(rot[40:], got[40:], rtol=1e-10)
    # and the field broadcasts like the others
    assert fld.radiance(x[:3, None], y[:3, None], 1.0, 0.0, 0.0, 1.0).shape == (3, 1)


def test_registry_and_refusals(model):
    assert isinstance(make_field("sg", 0.9, 0.5, model=model), SGField)
    assert isinstance(make_field("de", 0.9, 0.5, model=model), DEField)
    assert make_field("sg", 0.9, 0.5, model=model).inscatter_orders == "1+"
    with pytest.raises(TheoryParameterError, match="the diffusion field reads no model"):
        make_field("diffusion", 0.9, 0.5, model=model)
    with pytest.raises(LM.LobeModelError, match="outside the lobe model's range"):
        make_field("de", 0.9, 0.95, model=model)


FOG = {
    "unit": "mfp",
    "camera": {"type": "perspective", "position": [3, 0.5, 2], "look_at": [0, 0, 2],
               "up": [0, 0, 1], "fov": 30, "resolution": [6, 5]},
    # sigma_t = 2: the integrator's scaling L = sigma_t^2 L_mfp(sigma_t x) is part of the test
    "media": {"m": {"sigma_s": 1.8, "sigma_a": 0.2, "g": 0.6}},
    "shapes": [{"type": "sphere", "center": [0, 0, 0], "radius": 30, "interior": "m"}],
    "lights": [{"type": "beam", "origin": [0, 0, 0], "direction": [0.05, 0.1, 1.0],
                "power": 1.5}],
    "integrator": {"type": "model", "field": "sg", "gather": "point", "model": "lobes.h5"},
}


def write_scene(tmp_path, **integrator):
    d = copy.deepcopy(FOG)
    d["integrator"].update(integrator)
    d["integrator"] = {k: v for k, v in d["integrator"].items() if v is not None}
    path = tmp_path / "scene.yaml"
    path.write_text(yaml.safe_dump(d))
    return path


def test_scene_field_and_model_path(tmp_path, model_file):
    """``model:`` resolves against the scene file's folder, not the working directory; the
    normalised scene keeps the absolute path and parses back to itself."""
    sub = tmp_path / "elsewhere"
    sub.mkdir()
    cwd = os.getcwd()
    os.chdir(sub)
    try:
        for f in ("sg", "de"):
            s = load_scene(write_scene(tmp_path, field=f))
            assert s.integrator.field == f
            assert s.integrator.model == str(model_file.resolve())
            d = s.to_dict()
            assert d["integrator"]["model"] == str(model_file.resolve())
            assert parse_scene(yaml.safe_load(yaml.safe_dump(d))).to_dict() == d
    finally:
        os.chdir(cwd)
    # fields that read no model say nothing of one in their normalised form
    s = load_scene(write_scene(tmp_path, field="diffusion", model=None))
    assert "model" not in s.to_dict()["integrator"]


BAD = [
    ({"field": "diffusion"}, "integrator.model: the diffusion field reads no model (only the "
                             "fields de, sg do)"),
    ({"model": "nothere.h5"}, "integrator.model: cannot read lobe model"),
    ({"model": 3}, "integrator.model: must be a file path"),
    ({"medium_g": 0.95}, "media.m: the sg field: g 0.95, albedo 0.9 is outside the lobe "
                         "model's range: g in [0, 0.9]"),
    ({"medium_g": 0.5, "medium_absorb": 0.0}, "media.m: the sg field: g 0.5, albedo 1 is "
                                              "outside the lobe model's range"),
]


@pytest.mark.parametrize("change, message", BAD, ids=[m.split(":")[0] + str(i)
                                                     for i, (_, m) in enumerate(BAD)])
def test_scene_errors_one_line(tmp_path, capsys, model_file, change, message):
    change = dict(change)
    g = change.pop("medium_g", None)
    absorb = change.pop("medium_absorb", None)
    path = write_scene(tmp_path, **change)
    if g is not None:
        d = yaml.safe_load(path.read_text())
        d["media"]["m"]["g"] = g
        if absorb is not None:
            d["media"]["m"]["sigma_a"] = absorb
        path.write_text(yaml.safe_dump(d))
    before = sorted(os.listdir(tmp_path))
    status = main(["render", str(path), "-o", str(tmp_path / "o.h5"), "--quiet"])
    err = capsys.readouterr().err
    assert status == 2
    assert len(err.strip().splitlines()) == 1, err
    assert err.startswith(f"scatterlib: error: {path}: "), err
    assert message in err, err
    assert sorted(os.listdir(tmp_path)) == before


def test_scene_without_model_uses_the_packaged_one(tmp_path):
    """No ``model:``: the packaged model; where this scatterlib ships none, one line says so."""
    from scatterlib.lobes.field import load_model

    try:
        load_model()
    except LM.LobeModelError as exc:
        with pytest.raises(Exception, match="integrator.field: this scatterlib has no packaged"):
            load_scene(write_scene(tmp_path, model=None))
        assert "no packaged lobe model" in str(exc)
    else:
        assert load_scene(write_scene(tmp_path, model=None)).integrator.model is None


@pytest.mark.parametrize("lobe", LM.MODELS)
def test_render_is_single_plus_the_field_at_the_camera(tmp_path, model_file, lobe):
    """The model integrator with a lobe field: the image is the once-scattered light (the
    field 'single' render) plus power x sigma_t^2 x the field's radiance at the camera, in
    the beam frame, towards the camera (-d), at sigma_t x (camera - beam origin); computed
    here per pixel from the camera's rays."""
    from scatterlib.render.camera import camera_ray
    from scatterlib.render.integrators.model import beam_frame
    from scatterlib.render.scene import pack

    sc = load_scene(write_scene(tmp_path, field=lobe))
    img = render(sc).image
    single = render(load_scene(write_scene(tmp_path, field="single", model=None))).image
    pk = pack(sc)
    W, H = sc.camera.resolution
    e = np.array(FOG["lights"][0]["direction"], float)
    e /= np.linalg.norm(e)
    frame = beam_frame(e)
    st, power = 2.0, 1.5
    fld = make_field(lobe, 0.9, 0.6, model=str(model_file))
    want = np.empty((H, W))
    cam = np.array(FOG["camera"]["position"], float)
    q = st * (frame @ cam)
    for iy in range(H):
        for ix in range(W):
            o = camera_ray(pk.cam, ix + 0.5, iy + 0.5)
            d = -(frame @ np.array(o[3:6]))
            want[iy, ix] = power * st * st * fld.radiance(*q, *d)
    diff = img - single
    for c in range(3):
        np.testing.assert_allclose(diff[..., c], want, rtol=1e-9)
    assert np.all(single[..., 1] >= 0) and np.all(want > 0)


class _NoInscatterField(LobeField):
    """A field of the multiply scattered light without an in-scattering integral (none ships
    today; the check must still hold for one)."""

    name = "noinscatter"
    lobe = "sg"
    inscatter_orders = "none"


def test_gather_ray_needs_an_inscattering_of_all_light(tmp_path, capsys, model_file, monkeypatch):
    from scatterlib.theory import beamfield

    monkeypatch.setitem(beamfield.FIELDS, "noinscatter", _NoInscatterField)
    path = write_scene(tmp_path, field="noinscatter", gather="ray")
    assert main(["render", str(path), "-o", str(tmp_path / "o.h5"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "integrator.gather: the noinscatter field has no in-scattering integral of all " \
           "scattered light; use gather 'point'" in err, err
    path = write_scene(tmp_path, field="noinscatter", gather="point")
    assert load_scene(path).integrator.field == "noinscatter"


@pytest.mark.parametrize("lobe", LM.MODELS)
def test_inscatter_is_the_phase_weighted_lobe_plus_single(model, lobe):
    """inscatter(x, w) = int p_HG(w . w') L_lobe(x, w') dw' + (p * L_1)(x, w): the first term
    by brute force, a Gauss-Legendre x uniform product rule over the sphere of directions in
    the beam frame applied to the field's own radiance (independent of the tabulated
    convolution), at points where the lobe is broad; 1 % (the table's DE accuracy)."""
    from scatterlib.phase import hg_pdf
    from scatterlib.theory.single import inscatter_single_pencil

    g, albedo = 0.5, 0.9
    fld = make_field(lobe, albedo, g, model=model)
    mu, wmu = np.polynomial.legendre.leggauss(160)
    ph = (np.arange(320) + 0.5) * 2 * math.pi / 320
    s = np.sqrt(1 - mu ** 2)
    dirs = np.stack([s[:, None] * np.cos(ph), s[:, None] * np.sin(ph),
                     np.broadcast_to(mu[:, None], (160, 320))], axis=-1).reshape(-1, 3)
    wq = (wmu[:, None] * np.full(320, 2 * math.pi / 320)).ravel()
    rng = np.random.default_rng(3)
    for x, y, z in [(1.5, 0.5, 2.0), (0.0, 2.5, 4.0), (-2.0, -1.0, -0.5), (3.0, 1.0, 6.0)]:
        lobe_l = fld.radiance(x, y, z, dirs[:, 0], dirs[:, 1], dirs[:, 2])
        for _ in range(3):
            w = rng.standard_normal(3)
            w /= np.linalg.norm(w)
            want = np.sum(wq * hg_pdf(dirs @ w, g) * lobe_l)
            rho = math.hypot(x, y)
            wr = (x * w[0] + y * w[1]) / rho
            got = float(fld.inscatter(x, y, z, *w)) - float(
                inscatter_single_pencil(rho, z, wr, w[2], albedo, g))
            assert got == pytest.approx(want, rel=1e-2), (x, y, z, w)


@pytest.mark.parametrize("lobe", LM.MODELS)
def test_gather_ray_renders_the_camera_outside(tmp_path, model_file, lobe):
    """The lobe fields gathered along rays: the image is the once-scattered light plus the
    gathered in-scattering, finite and positive where the rays cross the medium, the camera
    outside it (a half-space seen from above)."""
    d = copy.deepcopy(FOG)
    d["camera"] = {"type": "perspective", "position": [0, -3, 3], "look_at": [0, 0, -1],
                   "up": [0, 0, 1], "fov": 40, "resolution": [6, 5]}
    d["shapes"] = [{"type": "halfspace", "point": [0, 0, 0], "normal": [0, 0, 1],
                    "interior": "m"}]
    d["lights"] = [{"type": "beam", "origin": [0, 0, 2], "direction": [0, 0, -1], "power": 1.0}]
    d["integrator"] = {"type": "model", "field": lobe, "gather": "ray", "model": "lobes.h5",
                       "nodes": 8}
    path = tmp_path / "half.yaml"
    path.write_text(yaml.safe_dump(d))
    img = render(load_scene(path)).image
    d["integrator"] = {"type": "model", "field": "single", "gather": "ray", "nodes": 8}
    path.write_text(yaml.safe_dump(d))
    single = render(load_scene(path)).image
    assert np.all(np.isfinite(img))
    assert np.all(img - single > 0)
