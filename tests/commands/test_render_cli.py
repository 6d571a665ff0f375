"""``scatterlib render`` end to end: files and attributes, reproducibility across thread
counts, time-limited rendering, interruption (one line, exit 130, no file)."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from scatterlib.render import load_scene, parse_scene, read_h5, render

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / "examples" / "scenes" / "halfspace_env.yaml"

BEAM = {"unit": "mfp",
        "camera": {"type": "orthographic", "position": [0, 0, 5], "look_at": [0, 0, 0],
                   "up": [0, 1, 0], "width": 8.0, "resolution": [8, 6], "seed": 4},
        "media": {"m": {"sigma_s": [0.9, 0.8, 0.6], "sigma_a": 0.05, "g": [0.5, 0.3, 0.0]}},
        "shapes": [{"type": "halfspace", "point": [0, 0, 0], "normal": [0, 0, 1],
                    "interior": "m", "boundary": {"ior": 1.33}}],
        "lights": [{"type": "beam", "origin": [-3, 0, 3], "direction": [1, 0, -1], "power": 1.0}]}


def test_cli_writes_image_png_exr(tmp_path):
    out, png, exr = tmp_path / "img.h5", tmp_path / "img.png", tmp_path / "img.exr"
    run = subprocess.run([sys.executable, "-m", "scatterlib", "render", str(EXAMPLE), "-o",
                          str(out), "--png", str(png), "--exr", str(exr), "--spp", "32",
                          "--exposure", "1"], capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stderr
    assert "render: wrote" in run.stderr            # progress on stderr
    img = read_h5(out)
    assert img.image.shape == (8, 8, 3) and img.image_err.shape == (8, 8, 3)
    a = img.attrs
    assert a["format"] == "scatterlib-render" and a["spp"] == 32 and a["seed"] == 1
    assert a["seconds"] > 0 and a["paths_per_second"] > 0 and a["software_version"]
    assert json.loads(a["scene"])["media"]["m"]["sigma_s"] == [0.9, 0.9, 0.9]
    import matplotlib.image

    pic = matplotlib.image.imread(png)
    assert pic.shape[:2] == (8, 8)
    # sRGB of 2 x 0.41: a mid-bright grey
    assert 0.6 < pic[..., 0].mean() < 0.95
    import OpenEXR

    with OpenEXR.File(str(exr)) as f:
        rgb = f.channels()["RGB"].pixels
    assert np.allclose(rgb, img.image.astype(np.float32))
    assert sorted(os.listdir(tmp_path)) == ["img.exr", "img.h5", "img.png"]


@pytest.mark.parametrize("integrator", ["path", "light"])
def test_same_seed_same_image_any_threads(integrator):
    import numba

    if integrator == "path":
        scene = load_scene(EXAMPLE)
    else:
        scene = parse_scene(BEAM)
    a = render(scene, spp=8, threads=1)
    b = render(scene, spp=8, threads=min(2, numba.config.NUMBA_NUM_THREADS))
    assert np.array_equal(a.image, b.image) and np.array_equal(a.image_err, b.image_err)
    assert a.attrs["scattering_events"] == b.attrs["scattering_events"]
    c = render(scene, spp=8, seed=99)
    assert not np.array_equal(a.image, c.image)


def test_image_orientation_follows_the_conventions():
    # an emitting square facing the camera, off-centre at +x (right) and +y (up), covers 81 %
    # of one pixel: resolution [4, 2] gives an image (2, 4), the square in row 0, column 3
    d = {"unit": "mfp",
         "camera": {"type": "orthographic", "position": [0, 0, 5], "look_at": [0, 0, 0],
                    "up": [0, 1, 0], "width": 4.0, "resolution": [4, 2], "seed": 1},
         "shapes": [{"type": "rectangle", "center": [0, 0, 0], "normal": [0, 0, 1],
                     "size": [100, 100], "bsdf": {"diffuse": 0.5}}],
         "lights": [{"type": "rectangle", "center": [1.5, 0.5, 1], "normal": [0, 0, 1],
                     "size": [0.9, 0.9], "radiance": 1.0}]}
    img = render(parse_scene(d), spp=256)
    lum = img.image[..., 0]
    assert lum.shape == (2, 4)
    assert abs(lum[0, 3] - 0.81) < 4 * img.image_err[0, 3, 0] + 1e-12
    lum[0, 3] = 0
    assert np.all(lum == 0)      # the floor is unlit: the light shines away from it


def test_time_limited_render(tmp_path):
    scene = load_scene(EXAMPLE)
    t0 = time.perf_counter()
    img = render(scene, time=1.5)
    el = time.perf_counter() - t0
    assert img.attrs["batches"] >= 2 and img.attrs["spp"] >= 2 and img.attrs["time_limit"] == 1.5
    assert el < 15
    assert np.all(np.isfinite(img.image_err)) and np.all(img.image_err > 0)


@pytest.fixture
def busy_machine():
    """Two CPU-bound processes beside the test (the machine under load), stopped after it."""
    procs = [subprocess.Popen([sys.executable, "-c", "import time\nt = time.time()\n"
                               "while time.time() - t < 120: pass"]) for _ in range(2)]
    yield
    for p in procs:
        p.kill()
        p.wait()


def _wait_for_library(proc, name, timeout=300.0):
    """Wait until the child has loaded a shared library whose path contains ``name``
    (/proc/PID/maps): numpy is loaded while the command line is parsed, llvmlite when the
    renderer's modules (numba) are imported, i.e. once scatterlib's own code runs."""
    maps = Path(f"/proc/{proc.pid}/maps")
    end = time.perf_counter() + timeout
    while time.perf_counter() < end:
        try:
            if name in maps.read_text():
                return
        except OSError:
            break
        time.sleep(0.05)
    pytest.fail(f"the child never loaded {name}")


@pytest.mark.skipif(not Path("/proc/self/maps").exists(), reason="needs /proc (Linux)")
@pytest.mark.parametrize("phase", ["parse", "compile", "render"])
@pytest.mark.parametrize("sig", ["SIGINT", "SIGTERM"])
def test_interrupted_render_exits_at_once(tmp_path, sig, phase, busy_machine):
    """An interrupt while the command line is parsed (numpy just loaded), while numba
    compiles the kernels from scratch (a fresh NUMBA_CACHE_DIR; signalled 2 s after numba's
    llvmlite is loaded: compiling takes far longer) or while the render runs (1 s after the
    start line) ends the command within seconds with one line, status 130 and no file, on a
    loaded machine."""
    out = tmp_path / "out"
    out.mkdir()
    env = dict(os.environ)
    if phase == "compile":
        env["NUMBA_CACHE_DIR"] = str(tmp_path / "numba-cache")
    proc = subprocess.Popen([sys.executable, "-m", "scatterlib", "render", str(EXAMPLE), "-o",
                             str(out / "out.h5"), "--png", str(out / "o.png"), "--spp",
                             "100000000"], stderr=subprocess.PIPE, text=True, env=env)
    if phase == "render":
        line = proc.stderr.readline()           # after loading (and compiling) the kernels
        assert "render:" in line and "pixels" in line, line
        time.sleep(1.0)
    elif phase == "compile":
        _wait_for_library(proc, "llvmlite")
        time.sleep(2.0)
    else:
        _wait_for_library(proc, "numpy")
    sent = time.perf_counter()
    proc.send_signal(getattr(signal, sig))
    err = proc.communicate(timeout=120)[1]
    took = time.perf_counter() - sent
    assert proc.returncode == 130, err
    assert took < 10.0, took
    assert "Traceback" not in err
    lines = [x for x in err.splitlines() if "error" in x or "interrupted" in x]
    assert lines == ["scatterlib: interrupted; no output was written"], err
    assert os.listdir(out) == []
