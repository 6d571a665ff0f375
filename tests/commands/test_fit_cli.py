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
    assert np.isnan(ff.param("sg", "fixed", "log_mu")[0, 0]) and ff.nonfinite_values() == 0
    assert ff.source("scene") == ds.attrs["source_scene"] == "pencil" and ff.light == "total"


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
    (["--mcmc-max-steps", "50"], "mcmc_settings.max_steps", "--mcmc-max-steps must be >= the chunk (200)"),
    (["--mcmc-walkers", "5"], "mcmc_settings.n_walkers", "--mcmc-walkers must be >= 8 (0: the default)"),
    (["--min-nonzero", "0"], "min_nonzero", "--min-nonzero must be >= 1"),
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
                 "chi2_sg_vs_de_fixed", "flattening", "corner_de_fixed"):
        assert f"{stem}.png" in names and f"{stem}.pdf" in names, stem
    assert all(os.path.getsize(p) > 1000 for p in paths)


@pytest.mark.slow
def test_real_pencil_de_vs_sg(tmp_path):
    """g = 0.9, albedo 0.5 (the master's report's case): report DE vs SG near the source. Not an
    assertion of who wins."""

    sim = tmp_path / "pencil.h5"
    rc = main(["simulate", "--scene", "pencil", "--g", "0.9", "--albedo", "0.5", "--photons", "3e5",
               "--seed", "3", "-o", str(sim), "--quiet"])
    if rc != 0:
        pytest.skip("tracer not available")
    out = tmp_path / "fits.h5"
    assert main(["fit", str(sim), "-o", str(out), "--mcmc", "none", "--variants", "fixed", "-q"]) == 0
    ff = FF.FitFile.open(out)
    r2 = ff.rho[:, None] ** 2 + ff.z[None, :] ** 2
    ok = ff.bin("fitted") > 0
    near = (r2 <= 1.0) & ok
    a, b = (ff.quantity(m, "fixed", "chi2_red") for m in ("sg", "de"))
    assert near.sum() > 50 and np.all(np.isfinite(a[ok])) and np.all(np.isfinite(b[ok]))
    frac = float(np.mean(b[near] < a[near]))
    print(f"\nreal pencil 3e5 photons: DE beats SG in {np.sum(b[near] < a[near])}/{near.sum()} bins with r <= 1 mfp "
          f"(median chi2_red SG {np.median(a[near]):.2f}, DE {np.median(b[near]):.2f})")
    assert 0.0 <= frac <= 1.0
