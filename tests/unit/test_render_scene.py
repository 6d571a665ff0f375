"""Scene files: validation (one line naming the field, exit 2, no output), presets and
units, shapes and meshes (BVH against brute force, mesh cube against the box)."""

import copy
import math
import os

import numpy as np
import pytest
import yaml

from scatterlib.cli import main
from scatterlib.errors import ScatterlibError
from scatterlib.render import parse_scene
from scatterlib.render.presets import PRESETS

BASE = {
    "unit": "mfp",
    "camera": {"type": "orthographic", "position": [0, 0, 5], "look_at": [0, 0, 0],
               "up": [0, 1, 0], "width": 1.0, "resolution": [4, 4], "spp": 4, "seed": 1},
    "media": {"m": {"sigma_s": 0.9, "sigma_a": 0.1, "g": 0.0}},
    "shapes": [{"type": "halfspace", "point": [0, 0, 0], "normal": [0, 0, 1], "interior": "m",
                "boundary": {"ior": 1.0}}],
    "lights": [{"type": "environment", "radiance": 1.0}],
    "integrator": {"type": "path"},
}


def edit(path, value):
    """BASE with the value at a dotted path replaced (list indices as numbers); value None
    deletes the key."""
    d = copy.deepcopy(BASE)
    keys = path.split(".")
    node = d
    for k in keys[:-1]:
        node = node[int(k)] if isinstance(node, list) else node[k]
    last = keys[-1]
    if isinstance(node, list):
        node[int(last)] = value
    elif value is None:
        del node[last]
    else:
        node[last] = value
    return d


BAD = [
    (edit("shapes.0.type", "cone"), "shapes[0].type: unknown shape 'cone'; known: box, halfspace"),
    (edit("media.m.sigma_s", -0.1), "media.m.sigma_s: negative value -0.1"),
    (edit("media.m.sigma_a", [0.1, -0.2, 0.1]), "media.m.sigma_a[1]: negative value -0.2"),
    (edit("camera.position", [0, 0, -1]), "camera.position: inside shapes[0] (halfspace)"),
    (edit("lights.0", {"type": "sphere", "center": [0, 0, 3], "radius": 0.5, "radiance": 1}) |
     {"camera": dict(BASE["camera"], look_at=[0, 0, 10])}, "camera: sees nothing"),
    (edit("media.m", {"preset": "Chocolate Soup"}) | {"unit": "mm"},
     "media.m.preset: unknown preset 'Chocolate Soup'; known: Apple"),
    (edit("media.m", {"preset": "Regular Milk"}), "media.m.preset: presets are per mm"),
    (edit("camera.zoom", 2), "camera.zoom: unknown key"),
    (edit("colour", "blue"), "colour: unknown key"),
    (edit("media.m.g", 1.0), "media.m.g: must lie in (-1, 1)"),
    (edit("shapes.0.interior", "milk"), "shapes[0].interior: unknown medium 'milk'"),
    (edit("lights.0", {"type": "beam", "origin": [0, 0, 3], "direction": [0, 0, -1], "power": 1}),
     "lights[0]: a beam is a delta light"),
    (edit("integrator.type", "light"), "lights[0]: the light tracer cannot start at an environment"),
    (edit("integrator.type", "bdpt"), "integrator.type: unknown integrator 'bdpt'"),
    (edit("integrator.max_scatter", -1), "integrator.max_scatter: must be >= 0, got -1"),
    (edit("integrator.max_scatter", 1.5), "integrator.max_scatter: must be an integer"),
    (edit("integrator.max_scatter", "two"), "integrator.max_scatter: must be an integer"),
    (edit("camera.resolution", [4, 0]), "camera.resolution: must be [width, height]"),
    (edit("camera.look_at", [0, 0, 5]), "camera.look_at: equals position"),
    (edit("camera.up", [0, 0, 2]), "camera.up: parallel to the view direction"),
    (edit("camera.fov", 30), "camera.fov: an orthographic camera has a width"),
    (edit("shapes.0", {"type": "mesh", "file": "nowhere.ply", "interior": "m"}),
     "nowhere.ply: no such file"),
    (edit("shapes.0", {"type": "rectangle", "center": [0, 0, 0], "normal": [0, 0, 1],
                       "size": [1, 1], "interior": "m"}), "shapes[0].interior: a rectangle"),
    (edit("shapes.0", {"type": "sphere", "center": [0, 0, 0], "radius": 1.0}),
     "shapes[0]: needs 'interior'"),
    (edit("shapes.0.radius", 1.0), "shapes[0].radius: unknown key"),
    (edit("lights", []), "lights: missing"),
    (edit("unit", "inch"), "unit: unknown unit 'inch'"),
    ({**edit("shapes.0", {"type": "sphere", "center": [0, 0, 0], "radius": 1.0, "interior": "m",
                          "boundary": {"ior": 1.5}}),
      "lights": [{"type": "beam", "origin": [0, 0, 3], "direction": [0, 0, -1], "power": 1}],
      "integrator": {"type": "auto"}}, "cannot be seen through the curved dielectric boundary"),
]


@pytest.mark.parametrize("data, message", BAD, ids=[m.split(":")[0] for _, m in BAD])
def test_bad_scene_one_line(tmp_path, capsys, data, message):
    scene = tmp_path / "scene.yaml"
    scene.write_text(yaml.safe_dump(data))
    out = tmp_path / "out.h5"
    status = main(["render", str(scene), "-o", str(out), "--png", str(tmp_path / "o.png"),
                   "--quiet"])
    err = capsys.readouterr().err
    assert status == 2
    assert len(err.strip().splitlines()) == 1, err
    assert err.startswith(f"scatterlib: error: {scene}: "), err
    assert message in err, err
    assert "Traceback" not in err
    assert sorted(os.listdir(tmp_path)) == ["scene.yaml"]


def test_bad_yaml_and_options(tmp_path, capsys):
    scene = tmp_path / "scene.yaml"
    scene.write_text("camera: [unclosed\n")
    assert main(["render", str(scene), "-o", str(tmp_path / "o.h5")]) == 2
    assert "not valid YAML" in capsys.readouterr().err
    scene.write_text(yaml.safe_dump(BASE))
    assert main(["render", str(scene), "-o", str(tmp_path / "o.h5"), "--spp", "1"]) == 2
    assert "--spp must be >= 2" in capsys.readouterr().err
    assert main(["render", str(scene), "-o", str(tmp_path / "nodir" / "o.h5")]) == 2
    assert "does not exist" in capsys.readouterr().err
    assert sorted(os.listdir(tmp_path)) == ["scene.yaml"]


def test_presets_units_and_reduced_coefficients():
    milk = PRESETS["Regular Milk"]
    d = edit("media.m", {"preset": "Regular Milk"}) | {"unit": "cm"}
    d["shapes"][0]["boundary"] = {"ior": "medium"}
    s = parse_scene(d)
    m = s.media["m"]
    assert np.allclose(m.sigma_s, 10 * np.array(milk.sigma_s))     # per mm -> per cm
    assert np.allclose(m.g, milk.g) and s.shapes[0].ior == 1.33
    # regular milk: sigma_t ~ 20 /mm and albedo 0.9999 (a 2 cm sphere is ~400 mfp deep)
    assert 18 < np.mean(m.sigma_t) / 10 < 22 and np.all(m.albedo > 0.999)
    d["media"]["m"] = {"preset": "Regular Milk", "reduced": True, "scale": 0.5}
    m = parse_scene(d).media["m"]
    assert np.allclose(m.sigma_s, 5 * np.array(milk.sigma_s) * (1 - np.array(milk.g)))
    assert np.all(m.g == 0) and np.allclose(m.sigma_a, 5 * np.array(milk.sigma_a))
    d["media"]["m"] = {"preset": "marble"}                          # Jensen: sigma_s' and g = 0
    d["unit"] = "mm"
    s = parse_scene(d)
    assert np.allclose(s.media["m"].sigma_s, [2.19, 2.62, 3.00]) and np.all(s.media["m"].g == 0)
    assert s.shapes[0].ior == 1.5
    # every preset: non-negative coefficients, |g| < 1, a refractive index
    for p in PRESETS.values():
        assert min(p.sigma_s) >= 0 and min(p.sigma_a) >= 0 and max(map(abs, p.g)) < 1
        assert p.ior > 1 and p.source in ("Narasimhan et al. 2006", "Jensen et al. 2001")


@pytest.mark.slow
def test_bvh_against_brute_force():
    from scatterlib.render.intersect import intersect
    from scatterlib.render.scene import pack

    rng = np.random.default_rng(0)
    V = rng.normal(size=(60, 3))
    F = rng.integers(0, 60, size=(200, 3))
    F = F[(F[:, 0] != F[:, 1]) & (F[:, 1] != F[:, 2]) & (F[:, 0] != F[:, 2])]
    d = copy.deepcopy(BASE)
    s = parse_scene(d)
    from scatterlib.render.shapes import Shape

    s.shapes = [Shape(0, "mesh", {"file": "-"}, diffuse=np.ones(3), vertices=V, faces=F)]
    pk = pack(s)
    tris = V[F]
    for _ in range(300):
        o = rng.normal(size=3) * 3
        dvec = rng.normal(size=3)
        dvec /= np.linalg.norm(dvec)
        t, k, *_ = intersect(*o, *dvec, 0.0, math.inf, -1, pk.shp_i, pk.shp_f, pk.tri,
                             pk.bvh_f, pk.bvh_i)
        best = math.inf
        for a, b, c in tris:          # Moller-Trumbore, brute force
            e1, e2 = b - a, c - a
            p = np.cross(dvec, e2)
            det = e1 @ p
            if det == 0:
                continue
            tv = o - a
            u = tv @ p / det
            q = np.cross(tv, e1)
            v = dvec @ q / det
            tt = e2 @ q / det
            if u >= 0 and v >= 0 and u + v <= 1 and tt > 0:
                best = min(best, tt)
        assert (k < 0 and best == math.inf) or t == pytest.approx(best, rel=1e-12)


def test_mesh_cube_renders_like_the_box(tmp_path):
    # the same unit cube as a closed OBJ mesh and as a box: same image within errors
    from tests.helpers.render_scenes import block_z

    from scatterlib.render import render

    obj = tmp_path / "cube.obj"
    v = [(x, y, z) for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    lines = [f"v {0.5 * a} {0.5 * b} {0.5 * c}" for a, b, c in v]
    for a, b, c, e in quads:
        lines += [f"f {a + 1} {b + 1} {c + 1}", f"f {a + 1} {c + 1} {e + 1}"]
    obj.write_text("\n".join(lines) + "\n")
    scenes = {}
    for seed, kind, shape in ((2, "box", {"type": "box", "center": [0, 0, 0], "size": [1, 1, 1],
                                 "rotation": [10, 20, 30]}),
                        (3, "mesh", {"type": "mesh", "file": str(obj), "rotation": [10, 20, 30]})):
        d = copy.deepcopy(BASE)
        d["camera"] = {"type": "perspective", "position": [0, -4, 2], "look_at": [0, 0, 0],
                       "up": [0, 0, 1], "fov": 30, "resolution": [8, 8], "seed": seed}
        d["media"]["m"] = {"sigma_s": [2.0, 1.0, 0.5], "sigma_a": 0.1, "g": 0.4}
        d["shapes"] = [dict(shape, interior="m", boundary={"ior": 1.4})]
        scenes[kind] = render(parse_scene(d, base=tmp_path), spp=256)
    assert parse_scene(d, base=tmp_path).shapes[0].contains([0, 0, 0])
    z = block_z(scenes["box"], scenes["mesh"])
    from scipy import stats

    # 1.05 x the 99.9 % point of chi^2 (see test_render_agree): false-alarm rate ~1e-3
    assert z.size > 8 and np.sum(z ** 2) < 1.05 * stats.chi2.ppf(0.999, z.size)


def test_scene_walkable_for_converters():
    s = parse_scene(edit("shapes.0", {"type": "box", "center": [1, 2, 3], "size": [2, 4, 6],
                                      "rotation": [0, 0, 90], "interior": "m"}) |
                    {"camera": dict(BASE["camera"], position=[0, 0, 10])})
    M = s.shapes[0].to_world()
    assert np.allclose(M @ [1, 1, 1, 1], [1 - 2, 2 + 1, 3 + 3, 1])   # corner of [-1, 1]^3
    d = s.to_dict()
    assert d["shapes"][0]["rotation"] == [0, 0, 90] and d["integrator"]["rr_depth"] == 5
    assert parse_scene(yaml.safe_load(yaml.safe_dump(d))).to_dict() == d
    with pytest.raises(ScatterlibError):
        parse_scene({"camera": 3})


def test_max_scatter_round_trip_and_stored(tmp_path):
    """integrator.max_scatter: absent or null = unlimited (None), kept in to_dict, the packed
    run settings and the stored scene JSON; refused by the Mitsuba converter."""
    from scatterlib.render import layout as L
    from scatterlib.render.film import read_h5
    from scatterlib.render.mitsuba import check_convertible
    from scatterlib.render.scene import pack

    s = parse_scene(BASE)
    assert s.integrator.max_scatter is None and s.to_dict()["integrator"]["max_scatter"] is None
    assert pack(s).ipar[L.IP_MAXSCATTER] == pack(s).ipar[L.IP_MAXEVENTS]
    assert parse_scene(yaml.safe_load(yaml.safe_dump(s.to_dict()))).to_dict() == s.to_dict()
    d = edit("integrator.max_scatter", 3)
    s = parse_scene(d)
    assert s.integrator.max_scatter == 3 and pack(s, "path").ipar[L.IP_MAXSCATTER] == 3
    assert parse_scene(yaml.safe_load(yaml.safe_dump(s.to_dict()))).to_dict() == s.to_dict()
    with pytest.raises(ScatterlibError, match="integrator.max_scatter: not converted"):
        check_convertible(s)
    scene = tmp_path / "scene.yaml"
    scene.write_text(yaml.safe_dump(d))
    assert main(["render", str(scene), "-o", str(tmp_path / "o.h5"), "--quiet"]) == 0
    assert read_h5(tmp_path / "o.h5").scene["integrator"]["max_scatter"] == 3
