"""``scatterlib fit``: output file layout, atomic write, one-line errors, figures, real pencil run."""

import os

import numpy as np
import pytest

from scatterlib.cli import main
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
    for key in ("sg_fixed", "sg_free", "de_fixed", "de_free"):
        assert ds[f"{key}_chi2_red"].dims == ("rho", "z")
        assert f"{key}_theta_p_err" in ds and f"{key}_status" in ds and f"{key}_mcmc_converged" in ds
    assert ds["de_free_cov"].dims == ("rho", "z", "de_free_param", "de_free_param_b")
    assert list(ds["de_free_param"].values) == ["log_m", "kappa", "gamma", "theta_p"]
    assert "settings" in ds.attrs and ds.attrs["source_scene"] == "pencil"
    # the empty bin is flagged, not fitted
    assert ds["de_free_status"].values[0, 0] & FL.NO_SIGNAL
    assert np.isnan(ds["de_free_kappa"].values[0, 0])
    # every fitted bin is finite
    ok = ds["fitted"].values > 0
    for name in ("de_free_kappa", "de_free_kappa_err", "de_free_chi2_red", "sg_fixed_lambda", "de_fixed_beta"):
        assert np.all(np.isfinite(ds[name].values[ok])), name
    # DE (the true model) recovered
    tp = ds["de_free_theta_p"].values
    for (i, j), x in truth.items():
        if ok[i, j]:
            assert abs(tp[i, j] - x[-1]) < 5 * ds["de_free_theta_p_err"].values[i, j] + 1e-3
    assert np.nanmedian(ds["de_free_chi2_red"].values) < 1.3
    # MCMC only where asked
    assert ds["mcmc_selected"].values.sum() == 1 and ds["de_free_mcmc_converged"].values[1, 2] == 1
    med, lo, hi = (ds[f"de_free_kappa_mcmc_{q}"].values[1, 2] for q in ("median", "p16", "p84"))
    assert lo < med < hi
    assert np.isnan(ds["de_free_kappa_mcmc_median"].values[2, 0])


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
    """g = 0.9, albedo 0.5 (the seed's case): report DE vs SG near the source. Not an assertion of who wins."""
    import xarray as xr

    sim = tmp_path / "pencil.h5"
    rc = main(["simulate", "--scene", "pencil", "--g", "0.9", "--albedo", "0.5", "--photons", "3e5",
               "--seed", "3", "-o", str(sim), "--quiet"])
    if rc != 0:
        pytest.skip("tracer not available")
    out = tmp_path / "fits.h5"
    assert main(["fit", str(sim), "-o", str(out), "--mcmc", "none", "--variants", "fixed", "-q"]) == 0
    ds = xr.open_dataset(out, engine="h5netcdf")
    r2 = ds.rho.values[:, None] ** 2 + ds.z.values[None, :] ** 2
    ok = ds["fitted"].values > 0
    near = (r2 <= 1.0) & ok
    a, b = ds["sg_fixed_chi2_red"].values, ds["de_fixed_chi2_red"].values
    assert near.sum() > 50 and np.all(np.isfinite(a[ok])) and np.all(np.isfinite(b[ok]))
    frac = float(np.mean(b[near] < a[near]))
    print(f"\nreal pencil 3e5 photons: DE beats SG in {np.sum(b[near] < a[near])}/{near.sum()} bins with r <= 1 mfp "
          f"(median chi2_red SG {np.median(a[near]):.2f}, DE {np.median(b[near]):.2f})")
    assert 0.0 <= frac <= 1.0
