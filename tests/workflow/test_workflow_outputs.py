"""Checks of the outputs of a real workflow run (the reduced CI sweep in .ci/run).

Skipped unless SCATTERLIB_WORKFLOW_RESULTS names the run's `outdir` (e.g. results/ci), because
they look at files the sweep made, not at code:

    snakemake --configfile config/ci.yaml
    snakemake --configfile config/ci.yaml --report results/ci/report.html
    SCATTERLIB_WORKFLOW_RESULTS=results/ci python -m pytest tests/workflow/test_workflow_outputs.py

Every file the config asks for exists; every HDF5 file opens with `scatterlib inspect` and
xarray and holds only finite numbers; every figure folder holds PNGs; the report embeds them.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from tests.helpers.workflow_layout import layout

ROOT = Path(__file__).resolve().parents[2]
RESULTS = os.environ.get("SCATTERLIB_WORKFLOW_RESULTS")
# .ci/run runs these after the workflow; before it (scripts/test.sh) they skip, also under CI
pytestmark = [pytest.mark.skipif(not RESULTS, reason="set SCATTERLIB_WORKFLOW_RESULTS to a workflow outdir"),
              pytest.mark.ci_may_skip]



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
    default = ROOT / "config" / "config.yaml"
    for extra in sorted((ROOT / "config").glob("*.yaml")):
        over = yaml.safe_load(extra.read_text())
        if (ROOT / over.get("outdir", "results")).resolve() == outdir.resolve():
            return layout.read_config(default, extra)
    return layout.read_config(default)


@pytest.fixture(scope="module")
def paths(outdir):
    """The run's results layout, below the absolute outdir."""
    return layout.Layout(outdir)


def points(config, scene):
    return layout.points(config, scene)


def h5_files(paths, config):
    files = []
    for scene in ("pencil", "point"):
        if not config[scene]["enabled"]:
            continue
        for g, a in points(config, scene):
            files += [Path(paths.result("chunk", scene=scene, g=g, albedo=a, chunk=k))
                      for k in range(config[scene]["chunks"])]
            files.append(Path(paths.result("sim", scene=scene, g=g, albedo=a)))
            if scene == "pencil" and config["fit"]["enabled"]:
                files.append(Path(paths.result("fits", g=g, albedo=a)))
    return files


def test_expected_files_exist(paths, config):
    for path in h5_files(paths, config):
        assert path.is_file(), path
    for scene in ("pencil", "point"):
        for g, a in points(config, scene):
            chunks = Path(paths.result("chunk", scene=scene, g=g, albedo=a, chunk=0)).parent
            assert len(list(chunks.glob("chunk*.h5"))) == config[scene]["chunks"], chunks
            assert Path(paths.result("inspect", scene=scene, g=g, albedo=a)).stat().st_size > 0
            if scene == "pencil":
                for folder in ("fit_figures", "pencil_validation"):
                    d = Path(paths.result(folder, g=g, albedo=a))
                    assert list(d.glob("*.png")), d
    for g in sorted({g for g, _ in points(config, "point")}):
        d = Path(paths.result("point_validation", g=g))
        assert list(d.glob("*.png")) and (d / "validation_table.csv").is_file(), d
    summary = Path(paths.result("summary"))
    assert list(summary.glob("*.png"))
    assert list(summary.glob("*.csv"))
    for name in summary_figures(config):
        assert (summary / f"{name}.png").is_file() and (summary / f"{name}.csv").is_file(), name


def test_mcmc_figures_where_mcmc_ran(paths, config):
    """A fit folder holds mcmc_<variant> exactly for the variants its fit file has MCMC results of
    (the points fitted with `fit.mcmc_args`)."""
    from scatterlib.lobes.figures import mcmc_ran
    from scatterlib.lobes.fitfile import MODELS, VARIANTS, FitFile

    if not (config["pencil"]["enabled"] and config["fit"]["enabled"]):
        pytest.skip("no pencil fits in this run")
    for g, a in points(config, "pencil"):
        ff = FitFile.open(paths.result("fits", g=g, albedo=a))
        d = Path(paths.result("fit_figures", g=g, albedo=a))
        for variant in VARIANTS:
            ran = any(mcmc_ran(ff, m, variant).any() for m in MODELS)
            assert (d / f"mcmc_{variant}.png").is_file() == ran, (g, a, variant)


def summary_figures(config):
    """The summary figures (each with its CSV of the same name) every run of `config` makes:
    the order shares and single-scattering extent wherever pencil points are validated (their
    order tallies are on by default)."""
    pencil = config["pencil"]
    orders = pencil["enabled"] and pencil.get("set", {}).get("orders", True) is not False
    if config["validate"]["enabled"] and config["summarize"]["enabled"] and orders:
        return ["order_shares", "single_dominance"]
    return []


def test_merged_files_pass_inspect(paths, config):
    for scene in ("pencil", "point"):
        for g, a in points(config, scene):
            path = paths.result("sim", scene=scene, g=g, albedo=a)
            proc = subprocess.run(
                [sys.executable, "-m", "scatterlib", "inspect", str(path)],
                capture_output=True, text=True, cwd=ROOT,
            )
            assert proc.returncode == 0, proc.stderr


def test_hdf5_files_open_and_are_finite(paths, config):
    import xarray as xr

    for path in h5_files(paths, config):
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


def _report_json(html: str, name: str):
    """A JSON object the report embeds as `var NAME = {...};`."""
    import json
    import re

    m = re.search(rf"var {name} = (\{{.*?\}});\n", html, re.S)
    assert m, f"no {name} in the report"
    return json.loads(m.group(1))


def test_report_embeds_every_figure(outdir, paths, config):
    """Every figure of every category (lobe fits, both validations, summary and the three
    studies) is in the built report, embedded, in its category, with its caption rendered:
    no template syntax left, the figure's own sentence where the caption branches on the figure
    name (tests/workflow/test_report.py renders the branches; here the real names must reach one), and
    the config values the study captions quote."""
    from tests.workflow.test_report import DECLARATIONS, _branches

    report = outdir / "report.html"
    assert report.is_file(), "build it with snakemake --report"
    html = report.read_text(errors="replace")
    results, categories = _report_json(html, "results"), _report_json(html, "categories")
    captions = {rule: (path.parent / kw["caption"]).resolve() for rule, path, kw in DECLARATIONS}
    figures = []  # (path, rule)
    for g, a in points(config, "pencil"):
        for folder, rule in (("fit_figures", "fit"), ("pencil_validation", "validate_pencil")):
            figures += [(f, rule) for f in Path(paths.result(folder, g=g, albedo=a)).glob("*.png")]
    for g in sorted({g for g, _ in points(config, "point")}):
        figures += [(f, "validate_point")
                    for f in Path(paths.result("point_validation", g=g)).glob("*.png")]
    figures += [(f, "summarize") for f in Path(paths.result("summary")).glob("*.png")]
    for name in summary_figures(config):  # the figures every such report must embed
        assert (Path(paths.result("summary")) / f"{name}.png") in {f for f, _ in figures}, name
    for study, rule, figure in (("convergence", "convergence_study", "convergence_figure"),
                                ("lobe_errors", "lobe_error_study", "lobe_error_figure"),
                                ("extremes", "extremes_study", "extremes_figure")):
        if config[study]["enabled"]:
            figures.append((Path(paths.result(figure)), rule))
    render = config["render"]
    if render["enabled"]:  # the report's rendered scenes and the renderer's error against time
        figures += [(Path(paths.result("render_png", render_scene=name)), "render")
                    for name, scene in render["scenes"].items() if scene["enabled"]]
        if render["convergence"]["enabled"]:
            figures.append((Path(paths.result("render_convergence_figure")), "render_convergence_study"))
    if config["model"]["enabled"]:  # the lobe model's cross-validation figures
        figures += [(f, "model_check") for f in Path(paths.result("model_check")).glob("*.png")]
        if config["model"]["render"]["enabled"]:
            figures += [(f, "model_render") for f in Path(paths.result("model_render")).glob("*.png")]
    assert {rule for _, rule in figures} == {rule for rule, _, _ in DECLARATIONS}, "a figure rule is missing"
    listed = {f for sub in categories.values() for files in sub.values() for f in files}
    for fig, rule in figures:
        key = str(fig.relative_to(ROOT) if fig.is_relative_to(ROOT) else fig)
        assert key in results, f"{fig} not in the report"
        entry = results[key]
        assert entry["name"] == fig.name and entry["job_properties"]["rule"] == rule, key
        assert entry["data_uri"].startswith("data:image/png") and "base64," in entry["data_uri"]
        assert key in listed, f"{key} in no category"
        caption = entry["caption"]
        assert caption.strip() and "{{" not in caption and "{%" not in caption, key
        branches = _branches(captions[rule].read_text())
        if branches:  # the figure's name selects a branch of its caption
            assert any(b in fig.stem for b in branches), (fig.stem, branches)
    for study in ("convergence", "extremes"):
        if config[study]["enabled"]:
            text = results[str(Path(paths.result(f"{study}_figure")).relative_to(ROOT))
                           if Path(paths.result(f"{study}_figure")).is_relative_to(ROOT)
                           else paths.result(f"{study}_figure")]["caption"]
            value = config[study]["g"] if study == "extremes" else config[study]["point"]["g"]
            assert str(value) in text, (study, value)
    assert set(categories) == {kw["category"] for _, _, kw in DECLARATIONS}


def test_study_outputs(paths, config):
    """The studies: figure-of-merit table, lobe-error table, extreme-case table, figures."""
    import csv

    if config["convergence"]["enabled"]:
        rows = list(csv.DictReader(open(paths.result("convergence_table"))))
        methods = {(r["scene"], r["backend"], r["estimator"], r["weighting"]) for r in rows}
        cv = config["convergence"]
        assert len(methods) == 2 * len(cv["backends"]) * len(cv["estimators"]) * len(cv["weightings"])
        assert all(float(r["fom_median"]) > 0 for r in rows)
        assert Path(paths.result("convergence_figure")).stat().st_size > 10_000
    if config["lobe_errors"]["enabled"]:
        rows = list(csv.DictReader(open(paths.result("lobe_error_table"))))
        assert {int(r["photons"]) for r in rows} == set(config["lobe_errors"]["photons"])
        assert Path(paths.result("lobe_error_figure")).is_file()
    if config["extremes"]["enabled"]:
        rows = list(csv.DictReader(open(paths.result("extremes_table"))))
        ex = config["extremes"]
        assert len(rows) == 2 * len(ex["g"]) * len(ex["albedo"]) * len(ex["backends"])
        assert all(r["all_finite"] == "True" for r in rows)
        assert all(r.get("fit_nonfinite_values", "0") in ("", "0") for r in rows)
        checked = [float(r["max_abs_moment_z"]) for r in rows if r["moments_checked"] == "True"]
        assert checked and max(checked) < 4.5  # 4 sigma per moment, fixed seed
        assert Path(paths.result("extremes_figure")).is_file()


def test_render_outputs(paths, config):
    """The renderer's report scenes (finite images, errors, PNG) and its error-against-time
    table (one row per run, finite errors) and figure."""
    import csv

    from scatterlib.render import read_h5

    render = config["render"]
    if not render["enabled"]:
        return
    for name, settings in render["scenes"].items():
        if not settings["enabled"]:
            continue
        img = read_h5(paths.result("render_image", render_scene=name))
        assert np.all(np.isfinite(img.image)) and np.all(np.isfinite(img.image_err)), name
        assert img.attrs["nonfinite_paths"] == 0 and img.attrs["truncated_paths"] == 0, name
        assert Path(paths.result("render_png", render_scene=name)).stat().st_size > 1000, name
    if render["convergence"]["enabled"]:
        rows = list(csv.DictReader(open(paths.result("render_convergence_table"))))
        assert len(rows) == len(render["convergence"]["times"])
        assert all(np.isfinite(float(r["rms_error"])) and float(r["rms_predicted"]) > 0
                   for r in rows)
        assert Path(paths.result("render_convergence_figure")).stat().st_size > 10_000


def test_model_outputs(paths, config):
    """The lobe model built by the workflow: it loads, covers the sweep's media, carries its
    provenance, evaluates finitely; its cross-validation has a row per medium and lobe model
    (the sweep's, the test media's and the held-out ones) with finite numbers, and its figures."""
    import csv

    from scatterlib.lobes.lobemodel import LobeModel

    model_cfg = config["model"]
    if not model_cfg["enabled"]:
        return
    model = LobeModel.load(paths.result("model"))
    assert model.g.tolist() == sorted(model_cfg["g"]) and model.albedo.tolist() == sorted(model_cfg["albedo"])
    assert "config/config.yaml" in model.attrs["config_files"]
    photons = json.loads(model.attrs["photons"])
    assert set(photons.values()) == {model_cfg["photons"]}
    g, a = model.g[-1], model.albedo[0]
    for lobe in ("sg", "de"):
        assert np.all(np.isfinite(model.fluence([0.0, 1.0, 50.0], [-1.0, 1.0, 3.0], g, a, lobe, single=False)))
    check = Path(paths.result("model_check"))
    rows = list(csv.DictReader(line for line in open(check / "crossval.csv") if not line.startswith("#")))
    n_media = len(model_cfg["g"]) * len(model_cfg["albedo"])
    kinds = {}
    for r in rows:
        kinds[r["kind"]] = kinds.get(r["kind"], 0) + 1
        assert np.isfinite(float(r["chi2_red_model"])) and np.isfinite(float(r["fluence_err_model"])), r
    assert kinds["in_model"] == 2 * n_media
    assert kinds.get("test", 0) == 2 * len(model_cfg.get("test_points", []))
    interior = (len(model_cfg["g"]) - 2) * len(model_cfg["albedo"]) + (len(model_cfg["albedo"]) - 2) * len(model_cfg["g"])
    assert kinds.get("leave_g_out", 0) + kinds.get("leave_albedo_out", 0) == 2 * interior
    for name in ("parameters_space", "parameters_medium", "crossval"):
        assert (check / f"{name}.png").stat().st_size > 10_000, name
    if model_cfg["render"]["enabled"]:  # the renders against the light tracer
        folder = Path(paths.result("model_render"))
        rows = list(csv.DictReader(line for line in open(folder / "results.csv") if not line.startswith("#")))
        scenes = {Path(s).stem for s in model_cfg["render"]["scenes"]}
        assert {r["scene"] for r in rows} == scenes
        for r in rows:
            assert np.isfinite(float(r["rel_rms_error"])) and float(r["seconds"]) >= 0, r
        for scene in scenes:
            for kind in ("compare", "profile"):
                assert (folder / f"{scene}_{kind}.png").stat().st_size > 5_000
        # the lobe fields ran along the rays in every scene, at the camera where it is inside
        # the medium (the fog scene)
        for scene in scenes:
            assert {"SG (ray)", "DE (ray)"} <= {r["method"] for r in rows if r["scene"] == scene}
        if "model_fog_beam" in scenes:
            assert {"SG (point)", "DE (point)"} <= {r["method"] for r in rows
                                                    if r["scene"] == "model_fog_beam"}
