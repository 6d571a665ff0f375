"""The convergence and extreme-case studies (scatterlib study ...) on small runs."""

import csv

import numpy as np
import pytest

from scatterlib.cli import main
from scatterlib.io import write_result
from scatterlib.studies import convergence as cv
from scatterlib.studies import extremes as ex
from tests.conftest import simulate


def test_convergence_errors_shrink_and_track_error_bars(tmp_path):
    """Point scene against the exact shell fluence: the realised RMS deviation is of the size
    of the error bars (0.5x to 2x at these photon counts: a loose but failing-if-biased
    check; a biased estimator would stall while the error bars shrink), and 16x the photons
    gives about 4x smaller error bars (within 25 %)."""
    kw = dict(scene="point", g=0.0, albedo=0.9, grid={"n_r": 20, "r_max": 4.0})
    small = cv.study_point("a", simulate(photons=20_000, seed=61, **kw))
    big = cv.study_point("b", simulate(photons=320_000, seed=62, **kw))
    assert 0.5 < big.rms_dev / big.rms_err < 2.0
    assert small.rms_err / big.rms_err == pytest.approx(4.0, rel=0.25)
    assert big.fom > 0


def test_study_cli_writes_tables_and_figures(tmp_path):
    files = []
    for est in ("collision", "track-length"):
        for n in (5_000, 20_000):
            res = simulate(scene="point", g=0.0, albedo=0.9, photons=n, seed=63, estimator=est,
                           grid={"n_r": 10, "r_max": 4.0})
            files.append(str(write_result(tmp_path / f"p_{est}_{n}.h5", res)))
    res = simulate(scene="pencil", g=0.9, albedo=0.9, photons=5_000, seed=64,
                   grid={"n_theta": 2, "n_phi": 2})
    files.append(str(write_result(tmp_path / "pencil.h5", res)))
    out = tmp_path / "out"
    assert main(["study", "convergence", *files, "--out-dir", str(out)]) == 0
    rows = list(csv.DictReader(open(out / "figure_of_merit.csv")))
    assert {(r["scene"], r["estimator"]) for r in rows} == {
        ("point", "collision"), ("point", "track-length"), ("pencil", "collision")}
    assert max(float(r["fom_ratio_to_best"]) for r in rows if r["scene"] == "point") == 1.0
    assert (out / "convergence.png").stat().st_size > 10_000
    assert main(["study", "extremes", *files[:2], "--out-dir", str(out)]) == 0
    rows = list(csv.DictReader(open(out / "extremes.csv")))
    assert all(r["all_finite"] == "True" for r in rows)
    assert (out / "extremes.png").exists()


def test_extremes_row_flags_albedo_one():
    res = simulate(scene="pencil", g=0.99, albedo=1.0, photons=500, seed=65, cutoff_radius=20.0,
                   grid={"n_theta": 4, "n_phi": 4})
    row = ex.study_row("x", res)
    assert row["all_finite"] and not row["moments_checked"]
    assert row["escaped"] == pytest.approx(1.0)
    assert row["cutoff_fluence_bias_1mfp"] < 0
    assert np.isfinite(row["fluence_axis_z1"]) and row["fluence_axis_z1"] > 0


def test_lobe_errors_shrink_with_photons(tmp_path):
    """LSQ errors of the lobe parameters in two bins fall roughly as N^-1/2: 16x the photons
    must shrink every error by a factor within [2, 8] (4 expected; loose because each error is
    itself a noisy estimate and the fit's weights come from the data)."""
    grid = {"rho_max": 1.0, "n_rho": 2, "z_min": 0.0, "z_max": 2.0, "n_z": 2,
            "n_theta": 18, "n_phi": 12}
    fits = []
    for n in (20_000, 320_000):
        sim = write_result(tmp_path / f"s{n}.h5", simulate(scene="pencil", g=0.9, albedo=0.5,
                                                           photons=n, seed=66, grid=grid))
        fit = tmp_path / f"f{n}.h5"
        assert main(["fit", str(sim), "-o", str(fit), "--mcmc", "none", "--variants", "fixed",
                     "--jobs", "1", "-q"]) == 0
        fits.append(str(fit))
    out = tmp_path / "le"
    assert main(["study", "lobe-errors", *fits, "--bin", "0,1", "--bin", "1,1",
                 "--out-dir", str(out)]) == 0
    rows = list(csv.DictReader(open(out / "lobe_errors.csv")))
    by = {}
    for r in rows:
        by.setdefault((r["model"], r["param"], r["i_rho"]), {})[int(r["photons"])] = float(r["lsq_err"])
    ratios = [v[20_000] / v[320_000] for v in by.values()]
    assert len(ratios) == 10
    assert all(2 < q < 8 for q in ratios), ratios
    assert (out / "lobe_errors.png").exists()
