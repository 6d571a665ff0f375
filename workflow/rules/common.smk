# Bookkeeping of the other rule files (no science). The config, validated, then read here and
# only here; the sweep's points; the results layout (workflow/layout.py); the one way of writing
# a `scatterlib simulate` command line; the targets of `rule all`.

import importlib.util
import shlex
import sys
from pathlib import Path

from snakemake.exceptions import WorkflowError
from snakemake.utils import validate


def _load_layout():
    """workflow/layout.py as a module (plain Python, shared with the tests)."""
    path = Path(workflow.basedir) / "workflow" / "layout.py"
    spec = importlib.util.spec_from_file_location("scatterlib_workflow_layout", path)
    loaded = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = loaded
    spec.loader.exec_module(loaded)
    return loaded


layout = _load_layout()
fmt = layout.fmt


wildcard_constraints:
    **layout.FIELDS,


# ---- configuration: validated before any job, then read into the names below ----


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

PATHS = layout.Layout(config["outdir"])
SEED = config["seed"]
BACKEND = config["backend"]
SWEEP = {scene: config[scene] for scene in ("pencil", "point")}
SCENES = [scene for scene in ("pencil", "point") if SWEEP[scene]["enabled"]]
SIMULATE = config["simulate"]
FIT = config["fit"]
# the light every `scatterlib fit` of the workflow fits (sweep, lobe-error study, extremes)
FIT_LIGHT = shlex.join(["--light", FIT.get("light", "multiple")])
VALIDATE = config["validate"]
SUMMARIZE = config["summarize"]
CONVERGENCE = config["convergence"]
LOBE_ERRORS = config["lobe_errors"]
EXTREMES = config["extremes"]
RESOURCES = config["resources"]
RENDER = config["render"]
MODEL = config.get("model", {"enabled": False})


def res(step, key):
    """Resource `key` (threads, mem_mb, runtime) of a step, from `resources.<step>`."""
    return RESOURCES[step][key]


def extra_args(section):
    """The `args` of a config section (VALIDATE, SUMMARIZE), quoted for the shell."""
    return shlex.join(section.get("args", []))


# ---- the sweep's points ----


def points(scene):
    """(g, albedo) texts of every point of a scene, in config order."""
    return layout.points(config, scene)


def point_g_values():
    """The point scene's g texts, ascending (one validation figure each)."""
    return sorted({g for g, _ in points("point")}, key=float)


def each_point(pattern, scene):
    """`pattern` (a rule's output) at every (g, albedo) point of `scene`, in config order."""
    return [expand(pattern, scene=scene, g=g, albedo=a)[0] for g, a in points(scene)]


# ---- the one `scatterlib simulate` command line ----


def simulate_command(
    output,
    threads,
    *,
    scene,
    g,
    albedo,
    photons,
    backend,
    chunk=None,
    estimator=None,
    weighting=None,
    batches=None,
    cutoff_radius=None,
    scene_config=None,
    sets=None,
    timeout=None,
):
    """The `scatterlib simulate` call of one job, quoted for the shell (shlex).

    Every simulation of the workflow uses the config's `seed`. Options left at None are not
    passed, so the tracer's defaults apply; `sets` are `--set KEY=VALUE` overrides and
    `timeout` (seconds) puts the call under `timeout`.
    """
    args = ["scatterlib", "simulate", "--scene", scene, f"--g={fmt(g)}",
            f"--albedo={fmt(albedo)}", "--photons", str(photons), "--seed", str(SEED)]
    if chunk is not None:
        args += ["--chunk", str(chunk)]
    args += ["--backend", backend, "--threads", str(threads)]
    if estimator is not None:
        args += ["--estimator", estimator]
    if weighting is not None:
        args += ["--weighting", weighting]
    if batches is not None:
        args += ["--batches", str(batches)]
    if cutoff_radius is not None:
        args += ["--cutoff-radius", fmt(cutoff_radius)]
    if scene_config:
        args += ["--config", scene_config]
    for key, value in (sets or {}).items():
        args += ["--set", f"{key}={str(value).lower() if isinstance(value, bool) else value}"]
    args += ["-o", output]
    if timeout is not None:
        args = ["timeout", str(timeout)] + args
    return shlex.join(args)


def sweep_options(scene):
    """Settings of the sweep's simulations of `scene`: `simulate.*`, `scene_config` and `set`."""
    return {
        "estimator": SIMULATE["estimator"],
        "weighting": SIMULATE["weighting"],
        "batches": SIMULATE.get("batches"),
        "cutoff_radius": SIMULATE.get("cutoff_radius"),
        "scene_config": SWEEP[scene].get("scene_config"),
        "sets": SWEEP[scene].get("set", {}),
    }


def scene_config_input(wildcards):
    """The scene YAML as an input file, so editing it reruns the simulations."""
    path = SWEEP[wildcards.scene].get("scene_config")
    return [path] if path else []


def split_photons(total, n, k):
    """Photons of chunk k of n: the total split as evenly as possible, summing exactly."""
    return total // n + (1 if k < total % n else 0)


def chunk_photons(wildcards):
    """Photons of one chunk of a sweep point."""
    sweep = SWEEP[wildcards.scene]
    return split_photons(sweep["photons"], sweep["chunks"], int(wildcards.chunk))


def chunk_command(wildcards, output, threads):
    """Chunk k of a sweep point: its share of the photons, random stream (seed, k)."""
    return simulate_command(
        output[0], threads, scene=wildcards.scene, g=wildcards.g, albedo=wildcards.albedo,
        photons=chunk_photons(wildcards), chunk=wildcards.chunk, backend=BACKEND,
        **sweep_options(wildcards.scene),
    )


def timed_threads():
    """Threads of a timed job: every core given to snakemake (`--cores`), so that it runs alone.

    The local scheduler starts a job only when its threads fit in the free cores, and every
    job holds at least one core, so a job holding all of them starts when nothing else runs
    and nothing starts beside it. Without `--cores` (a cluster executor) the job gets
    `resources.convergence.threads` and a node of its own (`slurm_extra`, studies.smk).
    """
    try:
        return workflow.cores
    except WorkflowError:
        return res("convergence", "threads")


def convergence_command(wildcards, output, threads):
    """One timed run of the convergence study: method, photons and repeat in the wildcards.

    Repeat r traces the random stream (seed, chunk r), so repeats are independent; the tracer
    uses every thread the job holds (PoCL takes every core by itself).
    """
    problem = CONVERGENCE[wildcards.scene]
    # the pencil's radiance is not what this study measures: two direction bins suffice
    grid = {"grid.n_theta": 2, "grid.n_phi": 2} if wildcards.scene == "pencil" else {}
    return simulate_command(
        output[0], threads, scene=wildcards.scene, g=problem["g"], albedo=problem["albedo"],
        photons=wildcards.photons, chunk=wildcards.repeat, backend=wildcards.backend,
        estimator=wildcards.estimator, weighting=wildcards.weighting, sets=grid,
    )


def lobe_error_command(wildcards, output, threads):
    """The lobe-error study's pencil point, traced like the sweep's pencil points."""
    return simulate_command(
        output[0], threads, scene="pencil", g=LOBE_ERRORS["g"], albedo=LOBE_ERRORS["albedo"],
        photons=wildcards.photons, backend=BACKEND, **sweep_options("pencil"),
    )


def extreme_command(wildcards, output, threads):
    """Photons per albedo, a far cut-off where photons die anyway, a near one at albedo 1."""
    albedos = [fmt(a) for a in EXTREMES["albedo"]]
    photons = EXTREMES["photons"][albedos.index(wildcards.albedo)]
    cutoff = EXTREMES["cutoff_radius_albedo1"] if float(wildcards.albedo) == 1.0 else 1e7
    return simulate_command(
        output[0], threads, scene=wildcards.scene, g=wildcards.g, albedo=wildcards.albedo,
        photons=photons, backend=wildcards.backend, cutoff_radius=cutoff,
        sets={f"grid.{k}": v for k, v in EXTREMES["grid"][wildcards.scene].items()},
        timeout=EXTREMES["timeout_s"],
    )


# ---- inputs that gather several jobs' outputs (rules.X.output, at call time) ----


def chunk_files(wildcards):
    """The chunks of one point, in chunk order."""
    return expand(
        rules.simulate_chunk.output[0], scene=wildcards.scene, g=wildcards.g,
        albedo=wildcards.albedo, chunk=range(SWEEP[wildcards.scene]["chunks"]),
    )


def point_files_for_g(wildcards):
    """Merged point-scene files of every albedo at one g (one validation figure)."""
    return [
        path
        for (g, _), path in zip(points("point"), each_point(rules.merge.output[0], "point"))
        if g == wildcards.g
    ]


def fit_args(wildcards):
    """`fit.mcmc_args` at the points listed in `fit.mcmc_points`, `fit.args` elsewhere."""
    here = (wildcards.g, wildcards.albedo)
    if any((fmt(p["g"]), fmt(p["albedo"])) == here for p in FIT.get("mcmc_points", [])):
        return shlex.join(FIT.get("mcmc_args", []))
    return shlex.join(FIT.get("args", []))


def fit_total_args(wildcards):
    """`fit_args` without emcee: the fit of all scattered light feeds the summary's chi^2 maps only."""
    return fit_args(wildcards) + " --mcmc none"


def fits_enabled():
    return "pencil" in SCENES and FIT["enabled"]


def validation_dirs():
    dirs = []
    if VALIDATE["enabled"]:
        if "pencil" in SCENES:
            dirs += each_point(rules.validate_pencil.output[0], "pencil")
        if "point" in SCENES:
            dirs += expand(rules.validate_point.output[0], g=point_g_values())
    return dirs


def compare_total():
    """Fit all scattered light too (rule fit_total) for the summary's side-by-side maps."""
    return fits_enabled() and FIT.get("light", "multiple") == "multiple" and FIT.get("compare_total", True)


def summary_inputs(wildcards):
    fits = each_point(rules.fit.output.fits, "pencil") if fits_enabled() else []
    if compare_total():
        fits += each_point(rules.fit_total.output.fits, "pencil")
    return {
        "fits": fits,
        "validation": validation_dirs(),
    }


def convergence_runs():
    """Every timed run of the study, once: each method of the table (backends x estimators x
    weightings) at `photons`, `repeats` times, and each `law.methods` at every `law.photons`,
    `law.repeats` times (a run both ask for is traced once)."""
    table = [(b, e, w, CONVERGENCE["photons"], r)
             for b in CONVERGENCE["backends"] for e in CONVERGENCE["estimators"]
             for w in CONVERGENCE["weightings"] for r in range(CONVERGENCE["repeats"])]
    law = CONVERGENCE["law"]
    law_runs = [(m["backend"], m["estimator"], m["weighting"], n, r) for m in law["methods"]
                for n in law["photons"] for r in range(law["repeats"])]
    runs = sorted({(scene, *run) for scene in ("point", "pencil") for run in table + law_runs})
    return [
        expand(rules.convergence_simulate.output[0], scene=s, backend=b, estimator=e,
               weighting=w, photons=n, repeat=r)[0]
        for s, b, e, w, n, r in runs
    ]


def extreme_runs(pattern, scenes, backends):
    """`pattern` at every extreme (g, albedo) of `scenes` x `backends`, in that nesting."""
    return expand(
        pattern,
        scene=scenes,
        g=[fmt(g) for g in EXTREMES["g"]],
        albedo=[fmt(a) for a in EXTREMES["albedo"]],
        backend=backends,
    )


# ---- the lobe model's sweep (workflow/rules/model.smk) ----


def model_points(extra=False):
    """(g, albedo) texts of the model's sweep, or with `extra` of its test points."""
    return layout.model_points(config, extra)


def model_sigma_tr(wildcards):
    """sigma_t' = 1 - albedo g of a model point: transport mean free paths -> mfp."""
    return 1.0 - float(wildcards.albedo) * float(wildcards.g)


def model_chunk_command(wildcards, output, threads):
    """Chunk k of a model point: the model's grid and cut-off, given in transport mean free
    paths, divided by sigma_t' (the order tallies are on: the fits need the multiple light)."""
    scale = 1.0 / model_sigma_tr(wildcards)
    grid = {f"grid.{k}": (v if k.startswith("n_") else fmt(v * scale))
            for k, v in MODEL["grid"].items()}
    grid.update(MODEL.get("set", {}))
    return simulate_command(
        output[0], threads, scene="pencil", g=wildcards.g, albedo=wildcards.albedo,
        photons=split_photons(MODEL["photons"], MODEL["chunks"], int(wildcards.chunk)),
        chunk=wildcards.chunk, backend=BACKEND,
        estimator=SIMULATE["estimator"], weighting=SIMULATE["weighting"],
        batches=SIMULATE.get("batches"), cutoff_radius=MODEL["cutoff_radius"] * scale,
        sets=grid,
    )


def model_chunk_files(wildcards):
    return expand(rules.model_simulate_chunk.output[0], g=wildcards.g,
                  albedo=wildcards.albedo, chunk=range(MODEL["chunks"]))


def model_fit_files(extra=False):
    return [expand(rules.model_fit.output[0], g=g, albedo=a)[0] for g, a in model_points(extra)]


def model_sim_files(extra=False):
    return [expand(rules.model_merge.output[0], g=g, albedo=a)[0] for g, a in model_points(extra)]


def model_targets():
    """The model file and its cross-validation, when `model.enabled`."""
    if not MODEL["enabled"]:
        return []
    targets = [str(p) for p in rules.model_build.output] + [str(p) for p in rules.model_check.output]
    if MODEL.get("render", {}).get("enabled", False):
        targets += [str(p) for p in rules.model_render.output]
    return targets


def model_render_command(input, output):
    """`scatterlib model render-compare` of the model's scenes with the built model."""
    r = MODEL["render"]
    return shlex.join(["scatterlib", "model", "render-compare", *input.scenes, "--model",
                       input.model[0], "--gt-time", fmt(r["gt_time"]), "--lt-times",
                       ",".join(fmt(t) for t in r["lt_times"]), "-o", output[0]])


# ---- targets of `rule all` ----


def final_targets():
    """Everything the sweep builds for the current config, point by point."""
    targets = []
    for scene in SCENES:
        per_point = [rules.merge.output[0], rules.inspect.output[0]]
        if scene == "pencil" and FIT["enabled"]:
            per_point += [rules.fit.output.fits, rules.fit.output.figures]
        for g, a in points(scene):
            targets += [expand(p, scene=scene, g=g, albedo=a)[0] for p in per_point]
    targets += validation_dirs()
    if SUMMARIZE["enabled"] and (fits_enabled() or VALIDATE["enabled"]):
        targets += [str(p) for p in rules.summarize.output]
    return targets


def study_targets():
    """The table of every enabled study (its figures come with it)."""
    targets = []
    if CONVERGENCE["enabled"]:
        targets.append(rules.convergence_study.output.table)
    if LOBE_ERRORS["enabled"]:
        targets.append(rules.lobe_error_study.output.table)
    if EXTREMES["enabled"]:
        targets.append(rules.extremes_study.output.table)
    return [str(t) for t in targets]


# ---- the renderer (workflow/rules/render.smk) ----


def render_convergence_times():
    """The convergence runs' render times as path texts, in config order."""
    return [fmt(t) for t in RENDER["convergence"]["times"]]


def render_targets():
    """The PNG (and so the HDF5) of every enabled report scene, and the renderer's
    error-against-time table and figure."""
    if not RENDER["enabled"]:
        return []
    targets = [expand(rules.render.output.png, render_scene=name)[0]
               for name, settings in RENDER["scenes"].items() if settings["enabled"]]
    if RENDER["convergence"]["enabled"]:
        targets += [str(p) for p in rules.render_convergence_study.output]
    return targets


def render_scene_file(wildcards):
    """The scene file of a `render.scenes` entry: its `file`, or examples/scenes/NAME.yaml."""
    return RENDER["scenes"][wildcards.render_scene].get(
        "file", f"examples/scenes/{wildcards.render_scene}.yaml")


def render_budget(settings):
    """`--time SECONDS` or `--spp N` of a scene entry (time wins when both are given)."""
    if settings.get("time") is not None:
        return ["--time", fmt(settings["time"])]
    return ["--spp", str(settings["spp"])] if settings.get("spp") is not None else []


def render_command(wildcards, input, output, threads):
    """`scatterlib render` of one report scene: HDF5 image and tone-mapped PNG."""
    settings = RENDER["scenes"][wildcards.render_scene]
    args = ["scatterlib", "render", input.scene, "-o", output.image, "--png", output.png,
            "--threads", str(threads), "--exposure", fmt(settings.get("exposure", 0.0))]
    return shlex.join(args + render_budget(settings))


def render_convergence_command(input, output, threads, seconds, seed):
    """A time-limited render of the convergence scene with its own seed."""
    return shlex.join(["scatterlib", "render", input.scene, "-o", output[0], "--time",
                       fmt(seconds), "--seed", str(seed), "--threads", str(threads)])
