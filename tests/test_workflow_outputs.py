"""Checks of the outputs of a real workflow run (the reduced CI sweep in .ci/run).

Skipped unless SCATTERLIB_WORKFLOW_RESULTS names the run's `outdir` (e.g. results/ci), because
they look at files the sweep made, not at code:

    snakemake --configfile config/ci.yaml
    snakemake --configfile config/ci.yaml --report results/ci/report.html
    SCATTERLIB_WORKFLOW_RESULTS=results/ci python -m pytest tests/test_workflow_outputs.py

Every file the config asks for exists; every HDF5 file opens with `scatterlib inspect` and
xarray and holds only finite numbers; every figure folder holds PNGs; the report embeds them.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
RESULTS = os.environ.get("SCATTERLIB_WORKFLOW_RESULTS")
pytestmark = pytest.mark.skipif(not RESULTS, reason="set SCATTERLIB_WORKFLOW_RESULTS to a workflow outdir")


def fmt(x):
    return format(float(x), ".12g")


@pytest.fixture(scope="module")
def outdir():
    path = Path(RESULTS)
    if not path.is_absolute():
        path = ROOT / path
    assert path.is_dir(), f"no results at {path}"
    return path


@pytest.fixture(scope="module")
def config(outdir):
    """The config of the run: config.yaml updated by the config file whose outdir is this one."""
    cfg = yaml.safe_load((ROOT / "config" / "config.yaml").read_text())
    for extra in sorted((ROOT / "config").glob("*.yaml")):
        over = yaml.safe_load(extra.read_text())
        if (ROOT / over.get("outdir", "results")).resolve() == outdir.resolve():
            for key, value in over.items():
                cfg[key] = {**cfg[key], **value} if isinstance(value, dict) else value
    return cfg


def points(config, scene):
    return [(fmt(g), fmt(a)) for g in config[scene]["g"] for a in config[scene]["albedo"]]


def h5_files(outdir, config):
    files = []
    for scene in ("pencil", "point"):
        if not config[scene]["enabled"]:
            continue
        for g, a in points(config, scene):
            d = outdir / scene / f"g{g}_a{a}"
            files += [d / "sim.h5", *sorted((d / "chunks").glob("chunk*.h5"))]
            if scene == "pencil" and config["fit"]["enabled"]:
                files.append(d / "fits.h5")
    return files


def test_expected_files_exist(outdir, config):
    for path in h5_files(outdir, config):
        assert path.is_file(), path
    for scene in ("pencil", "point"):
        for g, a in points(config, scene):
            d = outdir / scene / f"g{g}_a{a}"
            assert len(list((d / "chunks").glob("chunk*.h5"))) == config[scene]["chunks"], d
            assert (d / "sim.inspect.txt").stat().st_size > 0
            if scene == "pencil":
                assert list((d / "fit_figures").glob("*.png")), d
                assert list((d / "validation").glob("*.png")), d
    for g in sorted({g for g, _ in points(config, "point")}):
        d = outdir / "point" / "validation" / f"g{g}"
        assert list(d.glob("*.png")) and (d / "validation_table.csv").is_file(), d
    assert list((outdir / "summary").glob("*.png"))
    assert list((outdir / "summary").glob("*.csv"))


def test_merged_files_pass_inspect(outdir, config):
    for scene in ("pencil", "point"):
        for g, a in points(config, scene):
            path = outdir / scene / f"g{g}_a{a}" / "sim.h5"
            proc = subprocess.run(
                [sys.executable, "-m", "scatterlib", "inspect", str(path)],
                capture_output=True, text=True, cwd=ROOT,
            )
            assert proc.returncode == 0, proc.stderr


def test_hdf5_files_open_and_are_finite(outdir, config):
    import xarray as xr

    for path in h5_files(outdir, config):
        with xr.open_dataset(path, engine="h5netcdf") as ds:
            assert ds.data_vars, path
            for name, var in ds.data_vars.items():
                if np.issubdtype(var.dtype, np.floating) and "fits.h5" != path.name:
                    assert np.all(np.isfinite(var.values)), f"{path}: {name} not finite"
        if path.name == "fits.h5":
            # Fits hold the declared _FillValue (NaN in xarray) only where nothing was computed;
            # a fitted bin lacking a value, a stored NaN or a non-finite attribute is a bug.
            from scatterlib.lobes.fitfile import FitFile, missing_values

            assert missing_values(FitFile.open(path)) == {}, path
        with xr.open_dataset(path, engine="h5netcdf") as ds:
            if path.name == "sim.h5":
                assert ds.attrs["photons"] == config[path.parts[-3]]["photons"], path
                assert float(ds.attrs["g"]) == pytest.approx(float(path.parent.name[1:].split("_a")[0]))


def test_report_embeds_every_figure(outdir, config):
    report = outdir / "report.html"
    assert report.is_file(), "build it with snakemake --report"
    html = report.read_text(errors="replace")
    figures = list(outdir.glob("pencil/*/fit_figures/*.png"))
    figures += list(outdir.glob("pencil/*/validation/*.png"))
    figures += list(outdir.glob("point/validation/*/*.png"))
    figures += list(outdir.glob("summary/*.png"))
    assert figures
    for fig in figures:
        # Each result is a JSON entry keyed by its path, with its labels and the image embedded.
        key = f'"{fig.relative_to(ROOT) if fig.is_relative_to(ROOT) else fig}": {{"name": "{fig.name}"'
        assert key in html, f"{fig} not in the report"
    assert html.count("base64,") >= len(figures)


def test_study_outputs(outdir, config):
    """Issue-7 studies: figure-of-merit table, lobe-error table, extreme-case table, figures."""
    import csv

    if config["convergence"]["enabled"]:
        rows = list(csv.DictReader(open(outdir / "convergence" / "study" / "figure_of_merit.csv")))
        methods = {(r["scene"], r["backend"], r["estimator"], r["weighting"]) for r in rows}
        cv = config["convergence"]
        assert len(methods) == 2 * len(cv["backends"]) * len(cv["estimators"]) * len(cv["weightings"])
        assert all(float(r["fom_median"]) > 0 for r in rows)
        assert (outdir / "convergence" / "study" / "convergence.png").stat().st_size > 10_000
        assert (outdir / "convergence" / "lobe_errors" / "lobe_errors.png").is_file()
    if config["extremes"]["enabled"]:
        rows = list(csv.DictReader(open(outdir / "extremes" / "study" / "extremes.csv")))
        ex = config["extremes"]
        assert len(rows) == 2 * len(ex["g"]) * len(ex["albedo"]) * len(ex["backends"])
        assert all(r["all_finite"] == "True" for r in rows)
        assert all(r.get("fit_nonfinite_values", "0") in ("", "0") for r in rows)
        checked = [float(r["max_abs_moment_z"]) for r in rows if r["moments_checked"] == "True"]
        assert checked and max(checked) < 4.5  # 4 sigma per moment, fixed seed
        assert (outdir / "extremes" / "study" / "extremes.png").is_file()
