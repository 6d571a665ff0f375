"""``scatterlib summarize``: its tables against numbers recomputed here from its inputs.

Two pencil points are simulated and fitted (``scatterlib fit``, least squares only, a 2 x 2
grid), two point-scene files validated (``scatterlib validate``); summarize must then write
lobe_models.csv/.h5 whose every row equals what this test recomputes from the fit files read
with xarray (not through scatterlib's FitFile): per point, lobe-axis variant and region (all
fitted bins; bins with sqrt(rho^2 + z^2) < 1 mfp), the number of bins where both models have
a reduced chi^2, the fraction where the double exponential's is lower, and both medians;
validation.csv must be the validation tables' rows, in order; and the figures must exist.
Bad input: one line, exit status 2, no output directory. Deterministic (no statistical test).
"""

from __future__ import annotations

import csv
import os

import numpy as np
import pytest

from scatterlib.cli import main
from scatterlib.io import write_result
from scatterlib.lobes.fitfile import quantity_var
from tests.conftest import simulate

PENCIL = [(0.6, 0.9), (0.0, 0.5)]          # (g, albedo)
GRID = {"n_rho": 2, "n_z": 2}   # 4 bins, 2 of them near the source
NEAR = 1.0


def read_csv(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(line for line in fh if not line.startswith("#")))


@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    d = tmp_path_factory.mktemp("summarize")
    fits = []
    for g, a in PENCIL:
        sim = write_result(d / f"pen_g{g}_a{a}.h5", simulate(
            scene="pencil", g=g, albedo=a, photons=20_000, seed=5, grid=GRID))
        fit = d / f"fits_g{g}_a{a}.h5"
        assert main(["fit", str(sim), "-o", str(fit), "--mcmc", "none", "-q"]) == 0
        fits.append(str(fit))
        if (g, a) == PENCIL[0]:  # the same point fitted to all scattered light as well
            fit = d / f"fits_g{g}_a{a}_total.h5"
            assert main(["fit", str(sim), "-o", str(fit), "--light", "total", "--mcmc", "none", "-q"]) == 0
            fits.append(str(fit))
    points = [str(write_result(d / f"pt_a{a}.h5", simulate(scene="point", g=0.0, albedo=a,
                                                           photons=5000, seed=6,
                                                           grid={"n_r": 10, "r_max": 5.0})))
              for a in (0.5, 0.9)]
    val = d / "validation"
    assert main(["validate", *points, "--out-dir", str(val), "--quiet"]) == 0
    empty = d / "pencil_validation"   # a folder without a table: skipped
    empty.mkdir()
    pencil_dirs = []  # each pencil point validated on its own, as the workflow does
    for g, a in PENCIL:
        pv = d / f"pencil_validation_g{g}_a{a}"
        assert main(["validate", str(d / f"pen_g{g}_a{a}.h5"), "--out-dir", str(pv), "--quiet"]) == 0
        pencil_dirs.append(str(pv))
    return d, fits, [str(val), str(empty), *pencil_dirs]


def expected_lobe_rows(path):
    """The lobe table's rows of one fit file, from the file itself (xarray decodes the fill
    value of unfitted bins to NaN)."""
    import xarray as xr

    rows = []
    with xr.open_dataset(path, engine="h5netcdf") as ds:
        g, albedo = float(ds.attrs["source_g"]), float(ds.attrs["source_albedo"])
        light = str(ds.attrs.get("light", "total"))
        rho, z = np.meshgrid(ds["rho"].values, ds["z"].values, indexing="ij")
        near = np.sqrt(rho ** 2 + z ** 2) < NEAR
        for variant in ("fixed", "free"):
            sg = ds[quantity_var("sg", variant, "chi2_red")].values
            de = ds[quantity_var("de", variant, "chi2_red")].values
            both = ~np.isnan(sg) & ~np.isnan(de)
            for region, mask in (("all", both), ("near", both & near)):
                rows.append({"light": light, "g": g, "albedo": albedo, "variant": variant, "region": region,
                             "n_bins": int(mask.sum()),
                             "frac_de_better": float(np.mean(de[mask] < sg[mask])),
                             "median_chi2_red_sg": float(np.median(sg[mask])),
                             "median_chi2_red_de": float(np.median(de[mask])), "file": path})
    return rows


@pytest.mark.slow
def test_summarize_tables_match_the_inputs(inputs, capsys):
    d, fits, val = inputs
    out = d / "summary"
    assert main(["summarize", "--fits", *fits, "--validation", *val, "--out-dir", str(out)]) == 0
    assert "summarize: wrote" in capsys.readouterr().err
    expected = sorted((r for f in fits for r in expected_lobe_rows(f)),
                      key=lambda r: (r["light"], r["g"], r["albedo"], r["variant"], r["region"]))
    assert all(r["n_bins"] > 0 for r in expected)  # every region holds fitted bins
    got = read_csv(out / "lobe_models.csv")
    assert len(got) == len(expected) == 2 * 2 * (len(PENCIL) + 1)
    assert {r["light"] for r in got} == {"multiple", "total"}
    for row, exp in zip(got, expected):
        for key in ("light", "variant", "region", "file"):
            assert row[key] == exp[key], (key, row, exp)
        assert int(row["n_bins"]) == exp["n_bins"]
        for key in ("g", "albedo", "frac_de_better", "median_chi2_red_sg", "median_chi2_red_de"):
            assert float(row[key]) == pytest.approx(exp[key], rel=5e-6), (key, row)  # %.6g
    import xarray as xr

    with xr.open_dataset(out / "lobe_models.h5", engine="h5netcdf") as ds:
        for exp in expected:
            sel = ds.sel(light=exp["light"], variant=exp["variant"], region=exp["region"], g=exp["g"],
                         albedo=exp["albedo"])
            assert int(sel["n_bins"]) == exp["n_bins"]
            for key in ("frac_de_better", "median_chi2_red_sg", "median_chi2_red_de"):
                assert float(sel[key]) == pytest.approx(exp[key], rel=1e-12), key
        assert ds.sizes["g"] == 2 and ds.sizes["albedo"] == 2
        # the (g, albedo) pairs that were not simulated stay empty
        assert np.isnan(ds["frac_de_better"].sel(g=0.0, albedo=0.9)).all()
        # the point fitted to one light only is empty under the other
        assert np.isnan(ds["frac_de_better"].sel(light="total", g=PENCIL[1][0], albedo=PENCIL[1][1])).all()
    tables = read_csv(os.path.join(val[0], "validation_table.csv"))
    assert read_csv(out / "validation.csv") == tables
    # the order-share and single-dominance tables: the pencil validations' rows, gathered in
    # (g, albedo) order
    for name in ("order_shares.csv", "single_dominance.csv"):
        rows = [r for v in val[2:] for r in read_csv(os.path.join(v, name))]
        rows.sort(key=lambda r: (float(r["g"]), float(r["albedo"])))
        assert rows and read_csv(out / name) == rows, name
    shares = read_csv(out / "order_shares.csv")
    assert {r["region"] for r in shares} == {"near", "axis", "grid"}
    assert {r["label"] for r in shares} == {"uncollided", "once scattered", "twice or more"}
    for name in ("lobe_model_wins", "lobe_model_chi2", "validation_errors", "order_shares",
                 "single_dominance"):
        for ext in ("png", "pdf"):
            assert (out / f"{name}.{ext}").stat().st_size > 5000, name
    assert not [p for p in os.listdir(d) if p.startswith(".summary")]  # no temporary folder


@pytest.mark.slow
@pytest.mark.parametrize("case", ["nothing", "missing table", "not a fit file", "missing fit",
                                  "columns differ", "same light twice", "same point twice"])
def test_summarize_errors(inputs, capsys, case, tmp_path):
    d, fits, val = inputs
    other = tmp_path / "other.csv"
    other.write_text("a,b\n1,2\n")
    argv = {
        "nothing": [],
        "missing table": ["--validation", str(tmp_path / "none.csv")],
        "not a fit file": ["--fits", str(d / "pt_a0.5.h5")],
        "missing fit": ["--fits", str(tmp_path / "none.h5")],
        "columns differ": ["--validation", val[0], str(other)],
        "same light twice": ["--fits", fits[0], fits[0]],
        "same point twice": ["--validation", val[2], os.path.join(val[2], "order_shares.csv")],
    }[case]
    out = tmp_path / "summary"
    assert main(["summarize", *argv, "--out-dir", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("scatterlib: error: ") and len(err.strip().splitlines()) == 1, err
    assert "Traceback" not in err
    assert not out.exists()
    assert sorted(os.listdir(tmp_path)) == ["other.csv"]
