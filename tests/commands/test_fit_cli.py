"""``scatterlib fit``: output file layout, atomic write, one-line errors, figures, real pencil run."""

import itertools
import os

import numpy as np
import pytest

from scatterlib.cli import main
from scatterlib.lobes import fitfile as FF
from scatterlib.lobes import flags as FL
from scatterlib.lobes import synthetic as S

@pytest.fixture(scope="module")
def fake(tmp_path_factory):
    d = tmp_path_factory.mktemp("fit")
    path = str(d / "sim.h5")
    truth = S.write_fake_simulation(path, n_rho=3, n_z=4, n_theta=18, n_phi=18, model="de", empty_bins=[(0, 0)])
    return d, path, truth

@pytest.fixture(scope="module")
def fitted(fake):
    d, path, truth = fake
    out = str(d / "fits.h5")
    rc = main(["fit", path, "-o", out, "--mcmc", "list", "--mcmc-bin", "1,2", "--jobs", "2", "-q"])
    assert rc == 0
    return out, truth

def test_output_opens_in_xarray(fitted):
    import xarray as xr

    out, truth = fitted
    ds = xr.open_dataset(out, engine="h5netcdf")
    assert ds.sizes["rho"] == 3 and ds.sizes["z"] == 4
    for model, variant in itertools.product(FF.MODELS, FF.VARIANTS):
        assert ds[FF.quantity_var(model, variant, "chi2_red")].dims == ("rho", "z")
        for name in (FF.fit_var(model, variant, "theta_p", "err"), FF.quantity_var(model, variant, "status"),
                     FF.quantity_var(model, variant, "mcmc_converged")):
            assert name in ds
    assert ds[FF.cov_var("de", "free")].dims == FF.cov_dims("de", "free")
    assert list(ds[FF.cov_dims("de", "free")[2]].values) == ["log_m", "kappa", "gamma", "theta_p"]
    assert "settings" in ds.attrs and ds.attrs["source_scene"] == "pencil"
    # the empty bin is flagged, not fitted
    assert ds[FF.quantity_var("de", "free", "status")].values[0, 0] & FL.NO_SIGNAL
    assert np.isnan(ds[FF.fit_var("de", "free", "kappa")].values[0, 0])

def test_fit_results(fitted):
    out, truth = fitted
    ff = FF.FitFile.open(out)
    assert ff.fits() == [("sg", "fixed"), ("sg", "free"), ("de", "fixed"), ("de", "free")]
    # every fitted bin is finite
    ok = ff.bin("fitted") > 0
    for args in (("de", "free", "kappa"), ("de", "free", "kappa", "err"), ("sg", "fixed", "lambda"),
                 ("de", "fixed", "beta")):
        assert np.all(np.isfinite(ff.param(*args)[ok])), args
    assert np.all(np.isfinite(ff.quantity("de", "free", "chi2_red")[ok]))
    # DE (the true model) recovered
    tp, tp_err = ff.param("de", "free", "theta_p"), ff.param("de", "free", "theta_p", "err")
    for (i, j), x in truth.items():
        if ok[i, j]:
            assert abs(tp[i, j] - x[-1]) < 5 * tp_err[i, j] + 1e-3
    assert np.nanmedian(ff.quantity("de", "free", "chi2_red")) < 1.3
    # MCMC only where asked
    assert ff.bin("mcmc_selected").sum() == 1 and ff.quantity("de", "free", "mcmc_converged")[1, 2] == 1
    med, lo, hi = (ff.param("de", "free", "kappa", q)[1, 2] for q in ("mcmc_median", "mcmc_p16", "mcmc_p84"))
    assert lo < med < hi
    assert np.isnan(ff.param("de", "free", "kappa", "mcmc_median")[2, 0])

def test_layout_names_every_variable(fitted):
    """The layout functions name every data set of the file, and nothing else is in it."""
    import h5py

    out, _ = fitted
    named = {"rho", "z", "rho_edges", "z_edges"} | {FF.bin_var(n) for n in FF.BIN_VARIABLES}
    for model in FF.MODELS:
        named |= {FF.start_var(model, n) for n in FF.start_names(model)}
    for model, variant in itertools.product(FF.MODELS, FF.VARIANTS):
        named |= {FF.fit_var(model, variant, p, s) for s in FF.STATS for p in FF.params(model, variant, s)}
        named |= {FF.quantity_var(model, variant, q) for q in FF.QUANTITIES}
        named |= {FF.cov_var(model, variant), *FF.cov_dims(model, variant)[2:]}
    with h5py.File(out, "r") as f:
        assert set(f) == named

def test_reader_matches_xarray(fitted):
    """FitFile decodes the fill value as xarray does: the same arrays, NaN where nothing was computed."""
    import xarray as xr

    out, _ = fitted
    ff = FF.FitFile.open(out)
    ds = xr.open_dataset(out, engine="h5netcdf")
    compared = 0
    for model, variant in ff.fits():
        for stat in FF.STATS:
            for p in FF.params(model, variant, stat):
                np.testing.assert_array_equal(ff.param(model, variant, p, stat),
                                              ds[FF.fit_var(model, variant, p, stat)].values)
                compared += 1
        for q in FF.QUANTITIES:
            np.testing.assert_array_equal(ff.quantity(model, variant, q), ds[FF.quantity_var(model, variant, q)].values)
        np.testing.assert_array_equal(ff.cov(model, variant), ds[FF.cov_var(model, variant)].values)
    assert compared > 100
    assert np.isnan(ff.param("sg", "fixed", "log_mu")[0, 0])
    assert ff.source("scene") == ds.attrs["source_scene"] == "pencil"
    assert ff.light == ds.attrs["light"] == "multiple" and ds.attrs["light_dataset"] == "radiance_multiple"

def _corrupt(src, dst, edit):
    """A copy of fit file ``src`` at ``dst`` with ``edit(h5py.File)`` applied."""
    import shutil

    import h5py

    shutil.copy(src, dst)
    with h5py.File(dst, "r+") as f:
        edit(f)
    return dst

def _set(name, index, value):
    def edit(f):
        arr = f[name][()]
        arr[index] = value
        f[name][...] = arr
    return edit

def test_missing_values_finds_holes_in_fitted_bins(fitted, tmp_path):
    """A sound file has none; a fill value (or NaN) in a fitted bin's value, error, covariance
    or selected MCMC statistic, or a non-finite attribute, is found; the fill value where
    nothing was computed is not."""
    out, _ = fitted
    ff = FF.FitFile.open(out)
    assert FF.missing_values(ff) == {}
    fill = FF.FILL_VALUE
    kappa = FF.fit_var("de", "free", "kappa")
    assert np.isfinite(ff.param("de", "free", "kappa")[1, 2]) and ff.bin("mcmc_selected")[1, 2] == 1
    cases = {
        "value": (_set(kappa, (1, 2), fill), {kappa: 1}),
        "error": (_set(FF.fit_var("sg", "fixed", "log_mu", "err"), (2, 3), fill),
                  {FF.fit_var("sg", "fixed", "log_mu", "err"): 1}),
        "covariance": (_set(FF.cov_var("de", "fixed"), (1, 1, 0, 2), fill), {FF.cov_var("de", "fixed"): 1}),
        "mcmc": (_set(FF.fit_var("sg", "free", "log_lambda", "mcmc_p84"), (1, 2), fill),
                 {FF.fit_var("sg", "free", "log_lambda", "mcmc_p84"): 1}),
        "mcmc not run": (_set(FF.quantity_var("de", "fixed", "mcmc_converged"), (1, 2), -1),
                         {FF.quantity_var("de", "fixed", "mcmc_converged"): 1}),
        "stored nan": (_set(FF.quantity_var("de", "free", "chi2"), (0, 0), np.nan),
                       {"<stored non-finite values>": 1}),
        "attribute": (lambda f: f.attrs.__setitem__("fit_seconds", np.nan), {"attribute fit_seconds": 1}),
    }
    for name, (edit, expected) in cases.items():
        bad = FF.FitFile.open(_corrupt(out, tmp_path / f"{name}.h5", edit))
        assert FF.missing_values(bad) == expected, name
    # not computed, so not missing: MCMC of a bin not selected, anything of an unfitted bin
    assert np.isnan(ff.param("de", "free", "kappa", "mcmc_median")[2, 0]) and np.isnan(ff.param("de", "free", "kappa")[0, 0])

def test_missing_values_of_a_file_with_no_fitted_bin(tmp_path):
    """Albedo 0: no multiply scattered light, so no bin is fitted; the file lacks nothing and
    the extreme study's count reads it (it raised on the empty selection once)."""
    from scatterlib.io import write_result
    from scatterlib.studies.extremes import fit_summary
    from tests.conftest import simulate

    sim = write_result(tmp_path / "a0.h5", simulate(scene="pencil", g=0.9, albedo=0.0, photons=2000,
                                                    seed=5, grid={"n_rho": 3, "n_z": 4, "n_theta": 6,
                                                                  "n_phi": 6}))
    out = tmp_path / "a0.fits.h5"
    assert main(["fit", str(sim), "-o", str(out), "--mcmc", "none", "--jobs", "1", "-q"]) == 0
    ff = FF.FitFile.open(out)
    assert not np.any(ff.bin("fitted") > 0)
    assert FF.missing_values(ff) == {}
    assert fit_summary(str(out))["fit_nonfinite_values"] == 0


def test_extreme_study_counts_missing_values(fitted, tmp_path):
    from scatterlib.studies.extremes import fit_summary

    out, _ = fitted
    assert fit_summary(out)["fit_nonfinite_values"] == 0
    bad = _corrupt(out, tmp_path / "bad.h5", _set(FF.fit_var("de", "free", "kappa"), (1, 2), FF.FILL_VALUE))
    assert fit_summary(str(bad))["fit_nonfinite_values"] == 1

def test_layout_rejects_unknown_names():
    with pytest.raises(ValueError, match="stores no mcmc_tau of 'lambda'"):
        FF.fit_var("sg", "fixed", "lambda", "mcmc_tau")
    with pytest.raises(ValueError, match="stores no value of 'kappa'"):
        FF.fit_var("sg", "free", "kappa")
    with pytest.raises(ValueError, match="unknown statistic"):
        FF.fit_var("sg", "free", "log_mu", "mean")
    with pytest.raises(ValueError, match="no fit"):
        FF.quantity_var("xx", "fixed", "chi2")
    with pytest.raises(ValueError, match="unknown fit quantity"):
        FF.quantity_var("de", "fixed", "chi3")
    # theta_p: a value (the axis) in both variants, MCMC statistics only where it is fitted
    assert "theta_p" in FF.params("de", "fixed", "value") and "theta_p" not in FF.params("de", "fixed", "mcmc_median")
    assert FF.params("de", "free", "mcmc_tau") == ("log_m", "kappa", "gamma", "theta_p")

def test_refit_bin_reproduces_the_file(fake, fitted):
    """The corner plot's refit (pipeline.refit_bin with the file's settings) is the fit of the file."""
    from scatterlib.lobes import pipeline as P

    _, path, _ = fake
    out, _ = fitted
    ff = FF.FitFile.open(out)
    res = P.refit_bin(P.read_simulation(path), P.FitSettings.from_attrs(ff.settings), 1, 2)
    assert res.enough and set(res.fits) == set(ff.fits())
    for (model, variant), fit in res.fits.items():
        x = fit.lsq.x.copy()
        x[0] += res.log_scale
        med = fit.mcmc.median.copy()
        med[0] += res.log_scale
        for k, p in enumerate(FF.fitted_params(model, variant)):
            assert ff.param(model, variant, p)[1, 2] == x[k]
            assert ff.param(model, variant, p, "mcmc_median")[1, 2] == med[k]
        assert ff.quantity(model, variant, "mcmc_steps")[1, 2] == fit.mcmc.steps
        assert fit.mcmc.samples is not None

def test_bad_input_is_one_line_error(tmp_path, capsys):
    out = tmp_path / "o.h5"
    assert main(["fit", str(tmp_path / "missing.h5"), "-o", str(out)]) == 2
    (tmp_path / "junk.h5").write_text("not hdf5")
    assert main(["fit", str(tmp_path / "junk.h5"), "-o", str(out)]) == 2
    from scatterlib.io import write_result
    from tests.conftest import simulate

    write_result(tmp_path / "point.h5", simulate(scene="point", g=0.0, albedo=0.5, photons=500, seed=1))
    assert main(["fit", str(tmp_path / "point.h5"), "-o", str(out)]) == 2
    assert main(["fit", str(tmp_path / "point.h5"), "-o", str(out), "--models", "xx"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 4 and all(line.startswith("scatterlib: error: ") for line in err)
    assert "pencil" in err[2]
    assert not out.exists()

SETTING_ERRORS = [
    (["--subsamples", "13"], "n_sub", "--subsamples must be between 1 and 12"),
    (["--mcmc-ntau", "0"], "mcmc_settings.n_tau", "--mcmc-ntau must be > 0"),
    (["--mcmc-max-steps", "50"], "mcmc_settings.max_steps", "--mcmc-max-steps must be >= the chunk (100)"),
    (["--mcmc-walkers", "5"], "mcmc_settings.n_walkers", "--mcmc-walkers must be >= 8 (0: the default)"),
    (["--min-nonzero", "0"], "min_nonzero", "--min-nonzero must be >= 1"),
    (["--mcmc-de-shape", "-1"], "mcmc_settings.de_shape_scale", "--mcmc-de-shape must be >= 0 (0: no shape prior)"),
    (["--mcmc-de-shape", "nan"], "mcmc_settings.de_shape_scale", "--mcmc-de-shape must be >= 0 (0: no shape prior)"),
    (["--mcmc", "list", "--mcmc-bin", "7,0"], "mcmc_bins",
     "--mcmc-bin entry (7, 0) is outside the (rho, z) grid (3, 4)"),
]

@pytest.mark.parametrize("opts,setting,message", SETTING_ERRORS, ids=lambda v: str(v))
def test_setting_errors_name_options_only_on_the_command_line(fake, tmp_path, capsys, opts, setting, message):
    from scatterlib.lobes.pipeline import SettingsError

    _, path, _ = fake
    out = tmp_path / "o.h5"
    assert main(["fit", path, "-o", str(out), "-q", "--jobs", "1", *opts]) == 2
    assert capsys.readouterr().err.strip() == f"scatterlib: error: {message}"
    assert not out.exists()
    # the library names the setting, not the option
    from scatterlib.cli import fit as cli_fit

    with pytest.raises(SettingsError) as exc:
        cli_fit._run(_parse_fit([path, "-o", str(out), "-q", "--jobs", "1", *opts]))
    assert exc.value.setting == setting and "--" not in str(exc.value)
    assert cli_fit.OPTION_OF_SETTING[setting] in message

def _parse_fit(argv):
    import argparse

    from scatterlib.cli import fit as cli_fit

    sub = argparse.ArgumentParser().add_subparsers()
    cli_fit.register(sub)
    return sub.choices["fit"].parse_args(argv)

def test_library_errors_name_no_options():
    """No message raised in scatterlib/lobes mentions a command-line option (--something)."""
    import ast
    import pathlib
    import re

    import scatterlib.lobes

    found = []
    for path in pathlib.Path(scatterlib.lobes.__file__).parent.glob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Raise) and node.exc is not None:
                for const in ast.walk(node.exc):
                    if isinstance(const, ast.Constant) and isinstance(const.value, str) \
                            and re.search(r"--[a-z]", const.value):
                        found.append(f"{path.name}:{node.lineno}: {const.value}")
    assert found == []

def test_failed_write_leaves_nothing(fake, tmp_path, monkeypatch):
    d, path, _ = fake
    out = tmp_path / "f.h5"
    from scatterlib.lobes import fitfile

    real = fitfile._scale

    def boom(f, name, *a):
        if name == "z":
            raise RuntimeError("disk full")
        return real(f, name, *a)

    monkeypatch.setattr(fitfile, "_scale", boom)
    with pytest.raises(RuntimeError):
        main(["fit", path, "-o", str(out), "--mcmc", "none", "--jobs", "1", "-q", "--models", "sg",
              "--variants", "fixed"])
    assert os.listdir(tmp_path) == []

def test_figures(fake, fitted, tmp_path):
    from scatterlib.lobes.figures import make_figures

    _, path, _ = fake
    out, _ = fitted
    paths = make_figures(path, out, str(tmp_path / "fig"))
    names = {os.path.basename(p) for p in paths}
    for stem in ("lobes_fixed", "lobes_free", "profiles", "params_sg_fixed", "params_de_free",
                 "chi2_sg_vs_de_fixed", "flattening", "corner_de_fixed", "mcmc_fixed", "mcmc_free"):
        assert f"{stem}.png" in names and f"{stem}.pdf" in names, stem
    assert all(os.path.getsize(p) > 1000 for p in paths)
    # two worker processes draw the same figures, the same list in the same order
    par = make_figures(path, out, str(tmp_path / "fig2"), jobs=2)
    assert [os.path.basename(p) for p in par] == [os.path.basename(p) for p in paths]
    for a, b in zip(paths, par):
        if a.endswith(".png"):
            with open(a, "rb") as fa, open(b, "rb") as fb:
                assert fa.read() == fb.read(), a


@pytest.mark.parametrize("jobs", [1, 2])
def test_interrupt_while_drawing_leaves_fits_and_no_figures(fake, tmp_path, capsys, monkeypatch, jobs):
    """An interrupt in the figure phase (here raised by the corner plot, in a worker process
    with --jobs 2): one line that says the fit file was written, exit 130, the figure folder
    as it was before (no half of the figures, no temporary folder)."""
    from scatterlib.lobes import figures as FG

    def interrupted(*args):
        raise KeyboardInterrupt

    monkeypatch.setattr(FG, "fig_corner", interrupted)
    _, path, _ = fake
    out, figs = tmp_path / "f.h5", tmp_path / "fig"
    figs.mkdir()
    (figs / "old.png").write_bytes(b"x")
    rc = main(["fit", path, "-o", str(out), "--mcmc", "none", "--jobs", str(jobs), "-q", "--figures", str(figs)])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 130 and err == [f"scatterlib: interrupted; {out} was written, no figures"], err
    assert FF.FitFile.open(str(out)).has("sg", "fixed")
    assert sorted(os.listdir(tmp_path)) == ["f.h5", "fig"] and os.listdir(figs) == ["old.png"]


@pytest.mark.parametrize("mcmc_args, expected", [
    (["--mcmc", "none"], set()),
    (["--mcmc", "list", "--mcmc-bin", "1,2", "--mcmc-bin", "2,3", "--mcmc-variants", "fixed"], {"mcmc_fixed"}),
])
def test_mcmc_figure_only_where_mcmc_ran(fake, tmp_path, mcmc_args, expected):
    """mcmc_<variant> is drawn from the MCMC bins of that variant and nowhere else."""
    from scatterlib.lobes import figures as FG

    _, path, _ = fake
    out = str(tmp_path / "f.h5")
    assert main(["fit", path, "-o", out, "--models", "sg", "--variants", "fixed,free", "--jobs", "1", "-q",
                 *mcmc_args]) == 0
    ff = FF.FitFile.open(out)
    for variant in FF.VARIANTS:
        ran = FG.mcmc_ran(ff, "sg", variant)
        want = ff.bin("mcmc_selected") > 0 if f"mcmc_{variant}" in expected else np.zeros_like(ran)
        assert np.array_equal(ran, want), variant
    FG.pyplot()  # headless backend, as make_figures sets it
    os.makedirs(tmp_path / "fig")
    ctx, paths = FG._Ctx(path, out), []
    for variant in FF.VARIANTS:
        FG.fig_mcmc(ctx, str(tmp_path / "fig"), paths, variant)
    assert {os.path.splitext(os.path.basename(p))[0] for p in paths} == expected
    assert all(os.path.getsize(p) > 1000 for p in paths)

@pytest.mark.slow
def test_real_pencil_de_vs_sg(tmp_path):
    """g = 0.9, albedo 0.5 (the master's report's case): report DE vs SG near the source. Not an
    assertion of who wins."""

    sim = tmp_path / "pencil.h5"
    rc = main(["simulate", "--scene", "pencil", "--g", "0.9", "--albedo", "0.5", "--photons", "3e5",
               "--seed", "3", "-o", str(sim), "--quiet"])
    assert rc == 0, "simulate failed"  # a broken tracer fails this test, it does not skip it
    out = tmp_path / "fits.h5"
    assert main(["fit", str(sim), "-o", str(out), "--mcmc", "none", "--variants", "fixed", "-q"]) == 0
    ff = FF.FitFile.open(out)
    r2 = ff.rho[:, None] ** 2 + ff.z[None, :] ** 2
    ok = ff.bin("fitted") > 0
    near = (r2 <= 1.0) & ok
    a, b = (ff.quantity(m, "fixed", "chi2_red") for m in ("sg", "de"))
    assert near.sum() > 50 and np.all(np.isfinite(a[ok])) and np.all(np.isfinite(b[ok]))
    print(f"\nreal pencil 3e5 photons: DE beats SG in {np.sum(b[near] < a[near])}/{near.sum()} bins with r <= 1 mfp "
          f"(median chi2_red SG {np.median(a[near]):.2f}, DE {np.median(b[near]):.2f})")
    # What the numbers must satisfy whoever wins: the stored chi2_red is chi2 / dof, and no
    # model fits real data better than its noise. For a correct model chi2_red has sd
    # sqrt(2 / dof); the median over n near bins has sd ~1.25 sqrt(2 / dof_median) / sqrt(n),
    # so a median more than 6 of those below 1 is a bug in the weights or the chi^2
    # (false alarm < 1e-8), not chance.
    for m, chi2r in (("sg", a), ("de", b)):
        chi2, dof = ff.quantity(m, "fixed", "chi2"), ff.quantity(m, "fixed", "dof")
        np.testing.assert_allclose(chi2r[ok], chi2[ok] / dof[ok], rtol=1e-12)
        lo = 1 - 6 * 1.25 * np.sqrt(2 / np.median(dof[near])) / np.sqrt(near.sum())
        assert np.median(chi2r[near]) > lo, (m, np.median(chi2r[near]), lo, np.median(dof[near]))

def test_light_multiple_leaves_out_the_ridge(tmp_path):
    """``--light multiple`` (the default) fits ``radiance_multiple`` and records the light;
    ``--light total`` fits ``radiance``: here the same SG lobes plus a noiseless ridge in phi bin
    0 as high as the lobe's peak in each theta bin. The right model on the lobes alone gives a
    reduced chi^2 near 1 (dof ~ 160: 1 +- 0.11, so a median below 2 fails only on a real
    mismatch); the ridge lies tens of sigma off the smooth model (errors ~ peak / sqrt(3e3)), so
    the total's chi^2 is far larger in every bin."""
    sim = tmp_path / "sim.h5"
    S.write_fake_simulation(str(sim), n_rho=2, n_z=3, n_theta=18, n_phi=18, model="sg", empty_bins=[],
                            ridge=1.0)
    out = {light: tmp_path / f"{light}.h5" for light in ("multiple", "total")}
    assert main(["fit", str(sim), "-o", str(out["multiple"]), "--mcmc", "none", "--variants", "fixed",
                 "--models", "sg", "--jobs", "1", "-q"]) == 0
    assert main(["fit", str(sim), "-o", str(out["total"]), "--light", "total", "--mcmc", "none",
                 "--variants", "fixed", "--models", "sg", "--jobs", "1", "-q"]) == 0
    m, t = FF.FitFile.open(str(out["multiple"])), FF.FitFile.open(str(out["total"]))
    assert (m.light, m.attrs["light_dataset"]) == ("multiple", "radiance_multiple")
    assert (t.light, t.attrs["light_dataset"]) == ("total", "radiance")
    cm, ct = m.quantity("sg", "fixed", "chi2_red"), t.quantity("sg", "fixed", "chi2_red")
    assert np.all(np.isfinite(cm)) and np.median(cm) < 2.0, cm
    assert np.all(ct > 10 * cm), (ct, cm)

def test_light_multiple_needs_order_tallies(tmp_path, capsys):
    """A file without order tallies: --light multiple is one line and writes nothing; total fits."""
    sim = tmp_path / "sim.h5"
    S.write_fake_simulation(str(sim), n_rho=2, n_z=2, n_theta=12, n_phi=12, empty_bins=[], orders=False)
    out = tmp_path / "fits.h5"
    assert main(["fit", str(sim), "-o", str(out), "--mcmc", "none", "-q"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("scatterlib: error: ") and "--light total" in err[0], err
    assert not out.exists()
    assert main(["fit", str(sim), "-o", str(out), "--light", "total", "--mcmc", "none", "-q", "--jobs", "1"]) == 0
    assert FF.FitFile.open(str(out)).light == "total"

def _children(pid):
    """Process ids of the children of ``pid`` (Linux /proc)."""
    import glob

    kids = []
    for path in glob.glob(f"/proc/{pid}/task/*/children"):
        with open(path) as fh:
            kids += [int(k) for k in fh.read().split()]
    return kids

def _own_group_with_ctrl_c():
    """In the child before exec: its own process group (to signal it as a terminal would), and
    SIGINT at its default, so that Python installs its KeyboardInterrupt handler even when
    this test runs in the background (where a shell starts it with SIGINT ignored)."""
    import signal

    os.setsid()
    signal.signal(signal.SIGINT, signal.SIG_DFL)

def _alive(pid):
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().split(")")[-1].split()[0] != "Z"  # a zombie has exited
    except FileNotFoundError:
        return False

@pytest.mark.parametrize("sig,to_group", [("SIGINT", True), ("SIGTERM", False), ("SIGTERM", True)],
                         ids=["ctrl-c", "sigterm-parent", "sigterm-group"])
def test_interrupted_fit_with_workers(fake, tmp_path, sig, to_group):
    """Ctrl-C (SIGINT to the whole process group) or SIGTERM (to the parent, as a scheduler
    stops a job, or to the group) while 2 worker processes run emcee: exactly one line on
    stderr, exit 130, no output or temporary file, and no worker left running."""
    import signal
    import subprocess
    import sys
    import time

    _, path, _ = fake
    out = tmp_path / "fits.h5"
    # chains that never converge: the workers are busy until stopped
    proc = subprocess.Popen([sys.executable, "-m", "scatterlib", "fit", path, "-o", str(out), "--jobs", "2",
                             "--mcmc", "all", "--mcmc-max-steps", "10000000", "--mcmc-ntau", "1e9", "-q"],
                            stderr=subprocess.PIPE, text=True, preexec_fn=_own_group_with_ctrl_c)
    try:
        deadline = time.monotonic() + 120
        while len(_children(proc.pid)) < 2:
            assert proc.poll() is None, proc.stderr.read()
            assert time.monotonic() < deadline, "the workers did not start"
            time.sleep(0.2)
        workers = _children(proc.pid)
        time.sleep(2.0)  # the workers are inside their chains
        if to_group:
            os.killpg(proc.pid, getattr(signal, sig))
        else:
            proc.send_signal(getattr(signal, sig))
        err = proc.communicate(timeout=60)[1]
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert err.splitlines() == ["scatterlib: interrupted; no output was written"], err
    assert proc.returncode == 130
    assert os.listdir(tmp_path) == []
    time.sleep(0.5)
    assert not any(_alive(w) for w in workers), workers
