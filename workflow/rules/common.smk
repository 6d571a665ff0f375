# Helpers for the included rule files (config validation, sweep points, file names).
# No science here: only bookkeeping of which scatterlib command runs on which files.

import shlex

from snakemake.exceptions import WorkflowError
from snakemake.utils import validate


def _validate_config(config):
    """Validate the config against the schema; stop with one message naming the key."""
    import jsonschema

    try:
        validate(config, "../schemas/config.schema.yaml")
    except WorkflowError as exc:
        err = exc.__context__
        if not isinstance(err, jsonschema.ValidationError):
            raise
        where = [str(p) for p in err.absolute_path if not isinstance(p, int)]
        index = "".join(f"[{p}]" for p in err.absolute_path if isinstance(p, int))
        if err.validator == "additionalProperties":
            known = sorted(err.schema.get("properties", {}))
            unknown = sorted(set(err.instance) - set(known))
            keys = ", ".join(repr(".".join(where + [k])) for k in unknown)
            msg = f"unknown config key {keys}; known keys here: {', '.join(known)}"
        else:
            key = ".".join(where) + index or "(top level)"
            msg = f"invalid config key '{key}': {err.message}"
        raise WorkflowError(f"{msg} (schema: workflow/schemas/config.schema.yaml)") from None
    for scene in ("pencil", "point"):
        if config[scene]["chunks"] > config[scene]["photons"]:
            raise WorkflowError(
                f"invalid config key '{scene}.chunks': {config[scene]['chunks']} chunks"
                f" exceed the {config[scene]['photons']} photons of '{scene}.photons'"
            )


_validate_config(config)

OUT = config["outdir"].rstrip("/")
SCENES = [s for s in ("pencil", "point") if config[s]["enabled"]]


def fmt(x):
    """Canonical text of a parameter value in paths and on the command line (0.3 -> '0.3')."""
    return format(float(x), ".12g")


def points(scene):
    """(g, albedo) strings of every point of a scene, in config order."""
    return [(fmt(g), fmt(a)) for g in config[scene]["g"] for a in config[scene]["albedo"]]


def point_dir(scene, g, albedo):
    return f"{OUT}/{scene}/g{g}_a{albedo}"


def chunk_photons(wildcards):
    """Photons of one chunk: the point's total split as evenly as possible, summing exactly."""
    total = config[wildcards.scene]["photons"]
    n = config[wildcards.scene]["chunks"]
    k = int(wildcards.chunk)
    return total // n + (1 if k < total % n else 0)


def chunk_files(wildcards):
    n = config[wildcards.scene]["chunks"]
    d = point_dir(wildcards.scene, wildcards.g, wildcards.albedo)
    return [f"{d}/chunks/chunk{k}.h5" for k in range(n)]


def simulate_options(wildcards):
    """Optional `scatterlib simulate` arguments from the config, quoted for the shell."""
    sc = config[wildcards.scene]
    sim = config["simulate"]
    args = ["--estimator", sim["estimator"], "--weighting", sim["weighting"]]
    if sim.get("batches") is not None:
        args += ["--batches", str(sim["batches"])]
    if sim.get("cutoff_radius") is not None:
        args += ["--cutoff-radius", fmt(sim["cutoff_radius"])]
    if sc.get("scene_config"):
        args += ["--config", sc["scene_config"]]
    for key, value in sc.get("set", {}).items():
        if isinstance(value, bool):
            value = str(value).lower()
        args += ["--set", f"{key}={value}"]
    return shlex.join(args)


def scene_config_input(wildcards):
    """The scene YAML as an input file, so editing it reruns the simulations."""
    path = config[wildcards.scene].get("scene_config")
    return [path] if path else []


def extra_args(step):
    return shlex.join(config[step].get("args", []))


def fit_args(wildcards):
    """`fit.mcmc_args` at the points listed in `fit.mcmc_points`, `fit.args` elsewhere."""
    fit = config["fit"]
    here = (wildcards.g, wildcards.albedo)
    if any((fmt(p["g"]), fmt(p["albedo"])) == here for p in fit.get("mcmc_points", [])):
        return shlex.join(fit.get("mcmc_args", []))
    return shlex.join(fit.get("args", []))


def res(step, key):
    return config["resources"][step][key]


def point_files_for_g(wildcards):
    """Merged point-scene files of every albedo at one g (one validation figure)."""
    return [
        f"{point_dir('point', g, a)}/sim.h5" for g, a in points("point") if g == wildcards.g
    ]


def point_g_values():
    return sorted({g for g, _ in points("point")}, key=float)


def fit_files():
    return [f"{point_dir('pencil', g, a)}/fits.h5" for g, a in points("pencil")]


def validation_dirs():
    dirs = []
    if config["validate"]["enabled"]:
        if "pencil" in SCENES:
            dirs += [f"{point_dir('pencil', g, a)}/validation" for g, a in points("pencil")]
        if "point" in SCENES:
            dirs += [f"{OUT}/point/validation/g{g}" for g in point_g_values()]
    return dirs


def summary_inputs(wildcards):
    return {
        "fits": fit_files() if ("pencil" in SCENES and config["fit"]["enabled"]) else [],
        "validation": validation_dirs(),
    }


def final_targets():
    """Everything the default target builds for the current config."""
    targets = []
    for scene in SCENES:
        for g, a in points(scene):
            d = point_dir(scene, g, a)
            targets += [f"{d}/sim.h5", f"{d}/sim.inspect.txt"]
            if scene == "pencil" and config["fit"]["enabled"]:
                targets += [f"{d}/fits.h5", f"{d}/fit_figures"]
    targets += validation_dirs()
    if config["summarize"]["enabled"] and (
        (config["fit"]["enabled"] and "pencil" in SCENES) or config["validate"]["enabled"]
    ):
        targets.append(f"{OUT}/summary")
    return targets


# ---- issue 7 studies (workflow/rules/studies.smk) ----

from types import SimpleNamespace

CV = config["convergence"]
EX = config["extremes"]


def convergence_runs():
    """Every (scene, backend, estimator, weighting, photons) simulation of the study."""
    return [
        f"{OUT}/convergence/{scene}/{b}_{e}_{w}_n{n}.h5"
        for scene in ("point", "pencil")
        for b in CV["backends"]
        for e in CV["estimators"]
        for w in CV["weightings"]
        for n in CV["photons"]
    ]


def lobe_error_fits():
    lo = CV["lobes"]
    return [f"{OUT}/convergence/lobes/fits_n{n}.h5" for n in lo["photons"]]


def extreme_sims():
    return [
        f"{OUT}/extremes/{scene}/g{fmt(g)}_a{fmt(a)}_{b}.h5"
        for scene in ("pencil", "point")
        for g in EX["g"]
        for a in EX["albedo"]
        for b in EX["backends"]
    ]


def extreme_fits():
    return [
        f"{OUT}/extremes/pencil/g{fmt(g)}_a{fmt(a)}_{EX['backends'][0]}.fits.h5"
        for g in EX["g"]
        for a in EX["albedo"]
    ] if EX["fit"] else []


def extreme_options(wildcards):
    """Photons per albedo, a far cut-off where photons die anyway, a near one at albedo 1."""
    albedos = [fmt(a) for a in EX["albedo"]]
    photons = EX["photons"][albedos.index(wildcards.albedo)]
    cutoff = EX["cutoff_radius_albedo1"] if float(wildcards.albedo) == 1.0 else 1e7
    sets = [f"--set grid.{k}={v}" for k, v in EX["grid"][wildcards.scene].items()]
    return f"--photons {photons} --cutoff-radius {fmt(cutoff)} " + " ".join(sets)


def study_targets():
    targets = []
    if CV["enabled"]:
        targets += [f"{OUT}/convergence/study/figure_of_merit.csv",
                    f"{OUT}/convergence/lobe_errors/lobe_errors.csv"]
    if EX["enabled"]:
        targets.append(f"{OUT}/extremes/study/extremes.csv")
    return targets
