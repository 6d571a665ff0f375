"""The results layout of the scatterlib workflow: every path a rule writes, in one table.

The rules (through ``workflow/rules/common.smk``) and the checks of a finished run
(``tests/workflow/test_workflow_outputs.py``) both take their paths from here, so the layout is written
down once. Plain Python, no snakemake objects, so that a test can import it.

A path is named by its entry in :data:`RESULTS` (results) or :data:`LOGS` (one log and one
benchmark per rule) and filled in with the values of its fields::

    >>> paths = Layout("results")
    >>> paths.result("sim", scene="pencil", g=0.9, albedo=0.5)
    'results/pencil/g0.9_a0.5/sim.h5'
    >>> paths.result("sim", scene="pencil")          # fields left out stay rule wildcards
    'results/pencil/g{g}_a{albedo}/sim.h5'
    >>> paths.log("merge", scene="point", g=0, albedo=0.1)
    'results/logs/merge/point/g0_a0.1.log'

Numbers given for ``g`` and ``albedo`` are written by :func:`fmt`, the same text that goes on
the command line.
"""

from __future__ import annotations

import string
from pathlib import Path

# Every result below `outdir`, by name. The fields are the rules' wildcards.
RESULTS = {
    # The sweep: one folder per (scene, g, albedo) point.
    "chunk": "{scene}/g{g}_a{albedo}/chunks/chunk{chunk}.h5",
    "sim": "{scene}/g{g}_a{albedo}/sim.h5",
    "inspect": "{scene}/g{g}_a{albedo}/sim.inspect.txt",
    "fits": "pencil/g{g}_a{albedo}/fits.h5",
    "fits_total": "pencil/g{g}_a{albedo}/fits_total.h5",
    "fit_figures": "pencil/g{g}_a{albedo}/fit_figures",
    "pencil_validation": "pencil/g{g}_a{albedo}/validation",
    "point_validation": "point/validation/g{g}",
    "summary": "summary",
    # Error against run time.
    "convergence_run":
        "convergence/{scene}/{backend}_{estimator}_{weighting}_n{photons}_r{repeat}.h5",
    "convergence_table": "convergence/study/figure_of_merit.csv",
    "convergence_law_table": "convergence/study/law.csv",
    "convergence_runs_table": "convergence/study/convergence_runs.csv",
    "convergence_figure": "convergence/study/convergence.png",
    # Lobe-parameter uncertainty against photons.
    "lobe_error_sim": "lobe_errors/sim_n{photons}.h5",
    "lobe_error_fits": "lobe_errors/fits_n{photons}.h5",
    "lobe_error_table": "lobe_errors/study/lobe_errors.csv",
    "lobe_error_figure": "lobe_errors/study/lobe_errors.png",
    # Extreme-case suite.
    "extreme_sim": "extremes/{scene}/g{g}_a{albedo}_{backend}.h5",
    "extreme_fits": "extremes/pencil/g{g}_a{albedo}_{backend}.fits.h5",
    "extremes_table": "extremes/study/extremes.csv",
    "extremes_figure": "extremes/study/extremes.png",
    # The renderer: the master's report's scenes, error against render time.
    "render_image": "render/{render_scene}/image.h5",
    "render_png": "render/{render_scene}/image.png",
    "render_convergence_reference": "render/convergence/reference.h5",
    "render_convergence_run": "render/convergence/run_t{seconds}.h5",
    "render_convergence_table": "render/convergence/study/render_convergence.csv",
    "render_convergence_figure": "render/convergence/study/render_convergence.png",
    # The lobe model of the whole medium: its own pencil sweep on a grid in transport units,
    # the model built from its fits, and the model's cross-validation.
    "model_chunk": "model/sweep/g{g}_a{albedo}/chunks/chunk{chunk}.h5",
    "model_sim": "model/sweep/g{g}_a{albedo}/sim.h5",
    "model_fits": "model/sweep/g{g}_a{albedo}/fits.h5",
    "model": "model/lobe_model.h5",
    "model_check": "model/check",
    "model_render": "model/render",
}

# What each field may hold (the rules' wildcard constraints, regular expressions).
FIELDS = {
    "scene": "pencil|point",
    "g": r"-?[0-9.]+(e-?[0-9]+)?",
    "albedo": r"[0-9.]+(e-?[0-9]+)?",
    "chunk": r"[0-9]+",
    "backend": "numba|opencl",
    "estimator": "collision|track-length",
    "weighting": "implicit|analog",
    "photons": r"[0-9]+",
    "render_scene": r"[A-Za-z0-9_]+",
    "seconds": r"[0-9]+(\.[0-9]+)?",
    "repeat": r"[0-9]+",
}

# Log (logs/KEY.log) and benchmark (benchmarks/KEY.tsv) of each rule's job, by rule name.
LOGS = {
    "simulate_chunk": "simulate/{scene}/g{g}_a{albedo}/chunk{chunk}",
    "merge": "merge/{scene}/g{g}_a{albedo}",
    "inspect": "inspect/{scene}/g{g}_a{albedo}",
    "fit": "fit/pencil/g{g}_a{albedo}",
    "fit_total": "fit_total/pencil/g{g}_a{albedo}",
    "validate_point": "validate/point/g{g}",
    "validate_pencil": "validate/pencil/g{g}_a{albedo}",
    "summarize": "summarize/summary",
    "convergence_simulate":
        "convergence/{scene}/{backend}_{estimator}_{weighting}_n{photons}_r{repeat}",
    "convergence_study": "convergence/study",
    "lobe_error_simulate": "lobe_errors/sim_n{photons}",
    "lobe_error_fit": "lobe_errors/fit_n{photons}",
    "lobe_error_study": "lobe_errors/study",
    "extremes_simulate": "extremes/{scene}/g{g}_a{albedo}_{backend}",
    "extremes_fit": "extremes/pencil/g{g}_a{albedo}_{backend}.fit",
    "extremes_study": "extremes/study",
    "render": "render/{render_scene}",
    "render_convergence_reference": "render/convergence/reference",
    "render_convergence_run": "render/convergence/run_t{seconds}",
    "render_convergence_study": "render/convergence/study",
    "model_simulate_chunk": "model/simulate/g{g}_a{albedo}/chunk{chunk}",
    "model_merge": "model/merge/g{g}_a{albedo}",
    "model_fit": "model/fit/g{g}_a{albedo}",
    "model_build": "model/build",
    "model_check": "model/check",
    "model_render": "model/render",
}


def fmt(x) -> str:
    """Canonical text of a parameter value in paths and on the command line.

    The shortest form that round-trips a config value (0.3 -> '0.3', 0.0 -> '0', 1e-4 -> '0.0001').
    """
    return format(float(x), ".12g")


def _fields(template: str) -> set[str]:
    return {name for _, name, _, _ in string.Formatter().parse(template) if name}


class _KeepMissing(dict):
    """Format mapping that leaves fields without a value as `{field}` (a rule wildcard)."""

    def __missing__(self, key):
        return "{" + key + "}"


def _fill(template: str, values: dict) -> str:
    unknown = set(values) - _fields(template)
    if unknown:
        raise KeyError(f"{template!r} has no field {', '.join(sorted(unknown))}")
    text = {k: fmt(v) if k in ("g", "albedo") and not isinstance(v, str) else str(v)
            for k, v in values.items()}
    return template.format_map(_KeepMissing(text))


class Layout:
    """Paths of one workflow run below its `outdir`.

    Args:
        outdir: the run's root folder (config key `outdir`); a trailing slash is ignored.
    """

    def __init__(self, outdir: str | Path):
        self.outdir = str(outdir).rstrip("/") or "/"

    def result(self, name: str, **values) -> str:
        """Path of result `name` (a key of :data:`RESULTS`).

        Args:
            name: which result.
            **values: field values; fields left out stay as `{field}` wildcards.

        Raises:
            KeyError: unknown name, or a value for a field the path does not have.
        """
        return f"{self.outdir}/{_fill(RESULTS[name], values)}"

    def log(self, rule: str, **values) -> str:
        """Log file of one job of `rule` (a key of :data:`LOGS`): stdout and stderr."""
        return f"{self.outdir}/logs/{_fill(LOGS[rule], values)}.log"

    def benchmark(self, rule: str, **values) -> str:
        """Snakemake benchmark TSV of one job of `rule` (a key of :data:`LOGS`)."""
        return f"{self.outdir}/benchmarks/{_fill(LOGS[rule], values)}.tsv"


def read_config(*files: str | Path) -> dict:
    """The config snakemake builds from ``--configfile FILE ...``.

    Later files update earlier ones key by key, recursively (``snakemake.utils.update_config``);
    lists are replaced, not extended.
    """
    import yaml
    from snakemake.utils import update_config

    config: dict = {}
    for path in files:
        update_config(config, yaml.safe_load(Path(path).read_text()) or {})
    return config


def points(config: dict, scene: str) -> list[tuple[str, str]]:
    """(g, albedo) texts of every point of a scene of the sweep, in config order (g outer)."""
    return [(fmt(g), fmt(a)) for g in config[scene]["g"] for a in config[scene]["albedo"]]


def model_points(config: dict, extra: bool = False) -> list[tuple[str, str]]:
    """(g, albedo) texts of the lobe model's sweep (g outer), or with ``extra`` of its
    test points (``model.test_points``, traced like the sweep but not in the model)."""
    model = config["model"]
    if extra:
        return [(fmt(p["g"]), fmt(p["albedo"])) for p in model.get("test_points", [])]
    return [(fmt(g), fmt(a)) for g in model["g"] for a in model["albedo"]]
