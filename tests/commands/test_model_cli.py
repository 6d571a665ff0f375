"""The lobe model built from real fits of a small sweep (3 g x 3 albedo, 2e4 photons each, a
coarse grid in transport mfp): `scatterlib model build | check | show`, the model against the
per-bin fits it was built from, and the builder's errors. Deterministic (fixed seeds)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from scatterlib.cli import main
from scatterlib.lobes import lobemodel as LM
from scatterlib.lobes.fitfile import FitFile

G = (0.0, 0.5, 0.9)
ALBEDO = (0.5, 0.9, 0.99)
GRID_T = {"rho_max": 3.0, "z_min": -1.0, "z_max": 5.0}  # transport mfp


def _sim_and_fit(folder, g, albedo, grid_t=GRID_T, variants="free"):
    st = 1.0 - albedo * g
    sim = folder / f"sim_g{g}_a{albedo}.h5"
    fits = folder / f"fits_g{g}_a{albedo}.h5"
    sets = [f"grid.{k}={v / st!r}" for k, v in grid_t.items()]
    sets += ["grid.n_rho=6", "grid.n_z=12", "grid.n_theta=12", "grid.n_phi=12"]
    argv = ["simulate", "--quiet", "--g", str(g), "--albedo", str(albedo), "--photons", "2e4",
            "--threads", "1", "--cutoff-radius", repr(30.0 / st), "-o", str(sim)]
    for s in sets:
        argv += ["--set", s]
    assert main(argv) == 0
    assert main(["fit", "-q", str(sim), "-o", str(fits), "--variants", variants, "--mcmc", "none",
                 "--jobs", "1"]) == 0
    return sim, fits


@pytest.fixture(scope="module")
def sweep(tmp_path_factory):
    folder = tmp_path_factory.mktemp("model_sweep")
    pairs = [_sim_and_fit(folder, g, a) for g in G for a in ALBEDO]
    return folder, [s for s, _ in pairs], [f for _, f in pairs]


@pytest.fixture(scope="module")
def built(sweep):
    folder, _sims, fits = sweep
    path = folder / "model.h5"
    assert main(["model", "build", "-q", *map(str, fits), "-o", str(path)]) == 0
    return LM.LobeModel.load(str(path))


def test_model_reproduces_its_fits(sweep, built):
    """At every sweep medium and usable bin the model's coordinates are the fit's to 1e-6 of
    the fit's own standard error (the interpolation passes through its nodes)."""
    _folder, _sims, fits = sweep
    n_checked = 0
    for path in fits:
        ff = FitFile.open(str(path))
        g, albedo = float(ff.source("g")), float(ff.source("albedo"))
        st = 1.0 - albedo * g
        R, Z = np.meshgrid(ff.rho, ff.z, indexing="ij")
        for lobe in LM.MODELS:
            val, err, ok = LM._to_coords(lobe, ff, st)
            c = built.at(g, albedo, lobe).coordinates(R, Z)
            for name in LM.COORDS[lobe]:
                diff = c[name][ok] - val[name][ok]
                if name == "theta_p":
                    diff = LM._wrap(diff)
                assert np.all(np.abs(diff) <= 1e-6 * err[name][ok] + 1e-12), (path.name, lobe, name)
            n_checked += int(ok.sum())
    assert n_checked > 0.9 * len(fits) * 2 * 72  # nearly every bin has a usable fit here


def test_check_writes_table_and_figures(sweep, built, tmp_path, capsys):
    """`model check`: in the model its chi^2 is the fit's (same parameters); the held-out lines
    (g 0.5, albedo 0.9) predict finite values; figures written; nothing but the folder left."""
    import csv

    folder, sims, fits = sweep
    out = tmp_path / "check"
    code = main(["model", "check", "-q", str(folder / "model.h5"), "--fits", *map(str, fits),
                 "--sims", *map(str, sims), "-o", str(out)])
    assert code == 0
    rows = list(csv.DictReader(line for line in open(out / "crossval.csv") if not line.startswith("#")))
    kinds = {}
    for r in rows:
        kinds.setdefault(r["kind"], []).append(r)
        assert math.isfinite(float(r["chi2_red_model"])), r
    assert len(kinds["in_model"]) == 2 * 9
    for r in kinds["in_model"]:
        assert float(r["chi2_red_model"]) == pytest.approx(float(r["chi2_red_fit"]), rel=1e-6)
    assert len(kinds["leave_g_out"]) == 2 * 3 and len(kinds["leave_albedo_out"]) == 2 * 3
    for name in ("parameters_space", "parameters_medium", "crossval"):
        assert (out / f"{name}.png").stat().st_size > 10_000
    assert [p.name for p in tmp_path.iterdir()] == ["check"]  # no temporary folder left


def test_show_describes_the_model(sweep, built, capsys):
    folder, _sims, _fits = sweep
    assert main(["model", "show", str(folder / "model.h5")]) == 0
    text = capsys.readouterr().out
    assert "9 media" in text and "photons" in text


def test_build_errors_are_one_line(sweep, tmp_path, capsys):
    """Incomplete grid, two fits of one medium, a missing file, fits on other grids, fits
    without the free axis: exit 2, one line, no model file."""
    folder, _sims, fits = sweep
    out = tmp_path / "m.h5"
    cases = {
        "full g x albedo grid": fits[:-1],
        "two fit files of g": fits + [fits[0]],
        "cannot read fit file": fits[:-1] + [tmp_path / "missing.h5"],
    }
    for name in ("other_grid", "fixed_axis"):
        (tmp_path / name).mkdir()
    _sim, odd = _sim_and_fit(tmp_path / "other_grid", G[-1], ALBEDO[-1], {**GRID_T, "rho_max": 4.0})
    cases["not those of the model's grid"] = fits[:-1] + [odd]
    _sim, fixed = _sim_and_fit(tmp_path / "fixed_axis", G[-1], ALBEDO[-1], variants="fixed")
    cases["no free-axis"] = fits[:-1] + [fixed]
    for needle, files in cases.items():
        code = main(["model", "build", "-q", *map(str, files), "-o", str(out)])
        err = capsys.readouterr().err
        assert code == 2 and needle in err and len(err.strip().splitlines()) == 1, (needle, err)
        assert not out.exists()


def test_check_refuses_a_medium_outside_the_model(sweep, built, tmp_path, capsys):
    folder, sims, fits = sweep
    outside = tmp_path / "outside"
    outside.mkdir()
    sim, fit = _sim_and_fit(outside, 0.95, 0.9)
    code = main(["model", "check", "-q", str(folder / "model.h5"), "--fits", *map(str, fits),
                 "--sims", *map(str, sims), "--test-fits", str(fit), "--test-sims", str(sim),
                 "-o", str(tmp_path / "c")])
    err = capsys.readouterr().err
    assert code == 2 and "outside the lobe model's range" in err
    assert [p.name for p in tmp_path.iterdir()] == ["outside"]  # no output, no temporary folder


def test_render_compare(sweep, built, tmp_path, capsys):
    """`model render-compare` on the fog scene with this model: every method's row with a finite
    error, the lobe fields among them, both figures; bad times and a medium outside the model
    are one line, exit 2, no folder."""
    import csv
    from pathlib import Path

    folder, _sims, _fits = sweep
    scene = Path(__file__).resolve().parents[2] / "examples" / "scenes" / "model_fog_beam.yaml"
    out = tmp_path / "render"
    argv = ["model", "render-compare", "-q", str(scene), "--model", str(folder / "model.h5"),
            "-o", str(out)]
    assert main(argv + ["--gt-time", "2", "--lt-times", "0.5,1"]) == 0
    rows = list(csv.DictReader(line for line in open(out / "results.csv") if not line.startswith("#")))
    assert {r["method"] for r in rows} == {"SG (point)", "DE (point)", "SG (ray)", "DE (ray)",
                                           "diffusion", "Grosjean", "single", "diffusion (point)",
                                           "Grosjean (point)"}
    assert all(math.isfinite(float(r["rel_rms_error"])) for r in rows)
    assert (out / "model_fog_beam_compare.png").is_file() and (out / "model_fog_beam_profile.png").is_file()
    capsys.readouterr()
    bad = tmp_path / "bad"
    for extra, needle in ((["--lt-times", "1"], "two or more"), (["--lt-times", "a,b"], "expected numbers")):
        assert main(argv[:-1] + [str(bad)] + extra) == 2
        assert needle in capsys.readouterr().err
    hot = tmp_path / "hot.yaml"
    hot.write_text(scene.read_text().replace("sigma_s: 0.95, sigma_a: 0.05, g: 0.8",
                                             "sigma_s: 0.95, sigma_a: 0.05, g: 0.95"))
    assert main(["model", "render-compare", "-q", str(hot), "--model", str(folder / "model.h5"),
                 "-o", str(bad)]) == 2
    assert "outside the lobe model's range" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["hot.yaml", "render"]  # nothing else
