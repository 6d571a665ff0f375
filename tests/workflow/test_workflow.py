"""Tests of the Snakemake workflow (Snakefile, workflow/, config/, profiles/).

They check the workflow's bookkeeping, not the science: the full DAG of the default and CI
sweeps resolves, every bad config stops the run before any job with a message naming the key,
the lint passes, and (with a stand-in `scatterlib` on PATH that only creates the output files)
a finished sweep is not recomputed, while changing one g value recomputes only what depends on it.
The real reduced sweep runs in .ci/run (see docs/workflow.md).
"""

from __future__ import annotations

import os
import re
import shlex
import signal
import stat
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
import yaml

from tests.helpers.workflow_layout import layout

ROOT = Path(__file__).resolve().parents[2]
DEFAULT = ROOT / "config" / "config.yaml"
CI = ROOT / "config" / "ci.yaml"



def snakemake(*args, env=None, timeout=120):
    """Run snakemake in the repository root; return (exit status, stdout + stderr)."""
    proc = subprocess.run(
        [sys.executable, "-m", "snakemake", "--nolock", *map(str, args)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        env=env,
        timeout=timeout,
    )
    return proc.returncode, proc.stdout + proc.stderr


def job_counts(output: str) -> dict[str, int]:
    """The 'Job stats' table of a snakemake (dry) run as {rule: count}."""
    block = output.split("Job stats:", 1)[1]
    counts = {}
    for line in block.splitlines()[3:]:
        m = re.fullmatch(r"(\w+)\s+(\d+)", line.strip())
        if not m:
            break
        counts[m.group(1)] = int(m.group(2))
    return counts


def convergence_run_count(cv) -> int:
    """Timed runs: two scenes x the distinct (method, photons, repeat) of the table's grid at
    `photons` and the law's methods at `law.photons` (a run both ask for is traced once)."""
    table = {(b, e, w, cv["photons"], r) for b in cv["backends"] for e in cv["estimators"]
             for w in cv["weightings"] for r in range(cv["repeats"])}
    law = {(m["backend"], m["estimator"], m["weighting"], n, r) for m in cv["law"]["methods"]
           for n in cv["law"]["photons"] for r in range(cv["law"]["repeats"])}
    return 2 * len(table | law)


def expected_counts(config) -> dict[str, int]:
    """Jobs of every rule for a config with every scene, step and study enabled."""
    pen, pt = config["pencil"], config["point"]
    n_pen = len(pen["g"]) * len(pen["albedo"])
    n_pt = len(pt["g"]) * len(pt["albedo"])
    cv, lo, ex = config["convergence"], config["lobe_errors"], config["extremes"]
    n_ex = len(ex["g"]) * len(ex["albedo"])
    return {
        "simulate_chunk": n_pen * pen["chunks"] + n_pt * pt["chunks"],
        "merge": n_pen + n_pt,
        "inspect": n_pen + n_pt,
        "fit": n_pen,
        # the same fits of all scattered light, for the summary's side-by-side comparison
        **({"fit_total": n_pen} if config["fit"].get("light", "multiple") == "multiple"
           and config["fit"].get("compare_total", True) else {}),
        "validate_pencil": n_pen,
        "validate_point": len(pt["g"]),
        "summarize": 1,
        "convergence_simulate": convergence_run_count(cv),
        "convergence_study": 1,
        "lobe_error_simulate": len(lo["photons"]),
        "lobe_error_fit": len(lo["photons"]),
        "lobe_error_study": 1,
        # two scenes x every (g, albedo) x every backend; fits of the first backend's pencil runs
        "extremes_simulate": 2 * n_ex * len(ex["backends"]),
        "extremes_fit": n_ex,
        "extremes_study": 1,
        # the renderer: one job per enabled report scene; the error-against-time study
        "render": sum(1 for v in config["render"]["scenes"].values() if v["enabled"]),
        "render_convergence_reference": 1,
        "render_convergence_run": len(config["render"]["convergence"]["times"]),
        "render_convergence_study": 1,
        # the lobe model, when enabled: its sweep and test media, the build, the check
        **(model_counts(config["model"]) if config["model"]["enabled"] else {}),
        "all": 1,
    }


def model_counts(model) -> dict[str, int]:
    n = len(model["g"]) * len(model["albedo"]) + len(model.get("test_points", []))
    return {"model_simulate_chunk": n * model["chunks"], "model_merge": n, "model_fit": n,
            "model_build": 1, "model_check": 1,
            **({"model_render": 1} if model["render"]["enabled"] else {})}


@pytest.mark.parametrize("configs", [[DEFAULT], [DEFAULT, CI]], ids=["default", "ci"])
def test_full_dag_resolves(configs):
    """`snakemake -n` resolves every job of the sweep and the studies (forced, so existing
    results don't matter), no more and no fewer than the config asks for."""
    status, out = snakemake("-n", "--forceall", "--configfile", *configs)
    assert status == 0, out
    counts = job_counts(out)
    expected = expected_counts(layout.read_config(*configs))
    assert counts == {**expected, "total": sum(expected.values())}


def test_studies_write_to_their_own_folders():
    """Each study's jobs write below its own folder of the results layout."""
    status, out = snakemake("-n", "--forceall", "--configfile", DEFAULT, CI)
    assert status == 0, out
    folders = {
        "convergence_simulate": "results/ci/convergence/",
        "convergence_study": "results/ci/convergence/study/",
        "lobe_error_simulate": "results/ci/lobe_errors/",
        "lobe_error_fit": "results/ci/lobe_errors/",
        "lobe_error_study": "results/ci/lobe_errors/study/",
        "extremes_simulate": "results/ci/extremes/",
        "extremes_fit": "results/ci/extremes/",
        "extremes_study": "results/ci/extremes/study/",
    }
    seen = set()
    for rule, output in re.findall(r"^rule (\w+):\n(?:    .*\n)*?    output: (.*)$", out, re.M):
        if rule in folders:
            seen.add(rule)
            assert all(p.startswith(folders[rule]) for p in output.split(", ")), (rule, output)
    assert seen == set(folders)


def test_simulate_commands_are_quoted(tmp_path):
    """Every `scatterlib simulate` call splits back into the intended arguments, even with
    spaces in the output folder and in the scene file's path."""
    scene = tmp_path / "my scenes" / "a b.yaml"
    scene.parent.mkdir()
    scene.write_text("grid: {n_rho: 8}\n")
    outdir = tmp_path / "out dir"
    extra = tmp_path / "spaces.yaml"
    extra.write_text(
        f"outdir: '{outdir}'\n"
        f"pencil: {{g: [-0.5], albedo: [0.7], photons: 101, chunks: 2, scene_config: '{scene}',"
        " set: {grid.n_z: 8, include_uncollided: true}}\n"
        "point: {g: [0.5], albedo: [0.7], photons: 100, chunks: 1}\n"
    )
    status, out = snakemake("-n", "-p", "--forceall", "--configfile", DEFAULT, CI, extra)
    assert status == 0, out
    calls = [shlex.split(line.split(": ", 1)[1]) for line in out.splitlines()
             if line.startswith("Shell command: ") and "scatterlib simulate" in line]
    ci = layout.read_config(DEFAULT, CI)["model"]
    n_model = len(ci["g"]) * len(ci["albedo"]) + len(ci["test_points"])
    assert len(calls) == 2 + 1 + 20 + 2 + 24 + n_model  # chunks, convergence, lobe errors, extremes, model
    for argv in calls:
        argv = argv[argv.index("scatterlib"):argv.index(">")]
        assert argv[1] == "simulate"
        assert Path(argv[argv.index("-o") + 1]).is_relative_to(outdir), argv
        assert {"--scene", "--photons", "--seed", "--backend", "--threads", "-o"} <= set(argv)
    # the sweep's chunks (the timed convergence runs pass --chunk too: the repeat's stream)
    chunks = [a for a in calls if "/chunks/" in a[a.index("-o") + 1] and "/model/" not in a[a.index("-o") + 1]]
    pencil = [a for a in chunks if a[a.index("--scene") + 1] == "pencil"]
    assert len(pencil) == 2
    for argv in pencil:
        assert argv[argv.index("--config") + 1] == str(scene)
        assert "--g=-0.5" in argv and "include_uncollided=true" in argv
    assert sorted(int(a[a.index("--photons") + 1]) for a in pencil) == [50, 51]


def test_model_sweep_is_in_transport_units():
    """config/model.yaml runs the model's sweep and nothing else; each of its simulations gets
    the model's grid and cut-off, given in transport mfp, divided by sigma_t' = 1 - albedo g,
    so that every medium's bins are the same nodes in transport mfp."""
    model_yaml = ROOT / "config" / "model.yaml"
    status, out = snakemake("-n", "-p", "--forceall", "--configfile", DEFAULT, model_yaml)
    assert status == 0, out
    config = layout.read_config(DEFAULT, model_yaml)
    model = config["model"]
    assert set(job_counts(out)) == {*model_counts(model), "all", "total"}
    calls = [shlex.split(line.split(": ", 1)[1]) for line in out.splitlines()
             if line.startswith("Shell command: ") and "scatterlib simulate" in line]
    assert len(calls) == model_counts(model)["model_simulate_chunk"]
    for argv in calls:
        g = float(next(a for a in argv if a.startswith("--g=")).split("=")[1])
        albedo = float(next(a for a in argv if a.startswith("--albedo=")).split("=")[1])
        st = 1 - albedo * g
        sets = dict(argv[k + 1].split("=") for k, a in enumerate(argv) if a == "--set")
        for key in ("rho_max", "z_min", "z_max"):
            assert float(sets[f"grid.{key}"]) * st == pytest.approx(model["grid"][key], rel=1e-9)
        assert int(sets["grid.n_rho"]) == model["grid"]["n_rho"]
        assert float(argv[argv.index("--cutoff-radius") + 1]) * st == pytest.approx(model["cutoff_radius"])


@pytest.mark.parametrize("configs", [[DEFAULT], [DEFAULT, CI]], ids=["default", "ci"])
def test_sweep_tallies_scattering_orders(configs):
    """The pencil points carry the order tallies (on by default) and the finer split, so that
    validate writes their order-share tables and summarize its order-share figures."""
    config = layout.read_config(*configs)
    sets = config["pencil"].get("set", {})
    assert sets.get("orders", True) not in (False, "false")
    assert int(sets.get("order_split", 0)) >= 2
    assert config["validate"]["enabled"] and config["summarize"]["enabled"]


def test_default_sweep_covers_the_studied_values():
    """The default sweep holds at least the g and albedo values the study is about."""
    config = layout.read_config(DEFAULT)
    assert {0.0, 0.3, 0.6, 0.9} <= set(config["pencil"]["g"])
    assert {0.3, 0.5, 0.9, 0.99} <= set(config["pencil"]["albedo"])
    assert {0.0, 0.5, 0.9} <= set(config["point"]["g"])
    assert {0.1, 0.5, 0.9, 0.99} <= set(config["point"]["albedo"])


BAD_CONFIGS = {
    "g_out_of_range": (
        "pencil: {g: [0.0, 1.2]}",
        "invalid config key 'pencil.g[1]': 1.2 is greater than or equal to the maximum of 1",
    ),
    "g_minus_one": (
        "point: {g: [-1.0]}",
        "invalid config key 'point.g[0]': -1.0 is less than or equal to the minimum of -1",
    ),
    "albedo_above_one": (
        "point: {albedo: [0.5, 1.5]}",
        "invalid config key 'point.albedo[1]': 1.5 is greater than the maximum of 1",
    ),
    "negative_photons": (
        "pencil: {photons: -5}",
        "invalid config key 'pencil.photons': -5 is less than the minimum of 1",
    ),
    "photons_not_a_number": (
        "point: {photons: lots}",
        "invalid config key 'point.photons': 'lots' is not of type 'integer'",
    ),
    "unknown_backend": (
        "backend: cuda",
        "invalid config key 'backend': 'cuda' is not one of ['numba', 'opencl']",
    ),
    "misspelt_scene_key": (
        "pencil: {photon: 1000}",
        "unknown config key 'pencil.photon'",
    ),
    "misspelt_top_level_key": (
        "simulation: {estimator: collision}",
        "unknown config key 'simulation'",
    ),
    "unknown_estimator": (
        "simulate: {estimator: tracklength}",
        "invalid config key 'simulate.estimator': 'tracklength' is not one of",
    ),
    "more_chunks_than_photons": (
        "pencil: {photons: 3, chunks: 4}",
        "invalid config key 'pencil.chunks': 4 chunks exceed the 3 photons",
    ),
}


@pytest.mark.parametrize("name", sorted(BAD_CONFIGS))
def test_bad_config_stops_before_any_job(name, tmp_path):
    """A real (not dry) run with a bad value fails at once, naming the key, and writes nothing."""
    text, message = BAD_CONFIGS[name]
    outdir = tmp_path / "results"
    bad = tmp_path / "bad.yaml"
    bad.write_text(f"outdir: {outdir}\n{text}\n")
    status, out = snakemake("--cores", "1", "--configfile", bad)
    assert status != 0, out
    assert message in out, out
    assert "Traceback" not in out
    assert not outdir.exists()


def test_lint_passes():
    status, out = snakemake("--lint")
    assert status == 0, out
    assert "Congratulations, your workflow is in a good condition!" in out, out


def test_slurm_profile_sets_the_executor():
    profile = yaml.safe_load((ROOT / "profiles" / "slurm" / "config.yaml").read_text())
    assert profile["executor"] == "slurm"
    assert "default-resources" in profile


# A stand-in for the scatterlib CLI: it creates the files a command would write, nothing else,
# so the workflow's bookkeeping is tested in seconds without the tracer or the fits.
FAKE_SCATTERLIB = textwrap.dedent(
    """\
    #!{python}
    import sys
    from pathlib import Path

    args = sys.argv[1:]
    with open({calls!r}, "a") as log:
        log.write(" ".join(args) + "\\n")
    import os, time
    time.sleep(float(os.environ.get("FAKE_SCATTERLIB_SLEEP", "0")))  # a job that takes time
    def after(flag):
        return Path(args[args.index(flag) + 1]) if flag in args else None
    if args[0] == "inspect":
        print("valid file", args[1])
    for flag in ("-o", "--figures", "--out-dir"):
        path = after(flag)
        if path is None:
            continue
        if flag == "-o":
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(" ".join(args))
        else:
            path.mkdir(parents=True, exist_ok=True)
            (path / "figure.png").write_text("png")
    """
)


@pytest.fixture
def fake_cli(tmp_path):
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    calls = tmp_path / "calls.txt"
    exe = bin_dir / "scatterlib"
    exe.write_text(FAKE_SCATTERLIB.format(python=sys.executable, calls=str(calls)))
    exe.chmod(exe.stat().st_mode | stat.S_IEXEC)
    env = {**os.environ, "PATH": f"{bin_dir}{os.pathsep}{os.environ['PATH']}"}
    return env, calls


def test_rerun_only_what_changed(tmp_path, fake_cli):
    """A finished sweep runs nothing again; editing one g value reruns only its dependants."""
    env, calls = fake_cli
    outdir = tmp_path / "results"
    small = tmp_path / "small.yaml"
    base = (
        f"outdir: {outdir}\n"
        "pencil: {g: [0.0, 0.9], albedo: [0.5, 0.9], photons: 100, chunks: 2}\n"
        "point: {g: [0.0, 0.9], albedo: [0.5], photons: 100, chunks: 3}\n"
        # The studies have tests of their own (tests/commands/test_study_cli.py).
        "convergence: {enabled: false}\n"
        "lobe_errors: {enabled: false}\n"
        "extremes: {enabled: false}\n"
        "render: {enabled: false}\n"  # its rules: tests/workflow/test_workflow_outputs.py
        # least squares everywhere but at one point (config.yaml runs emcee at every point)
        "fit: {args: ['--mcmc', 'none'], mcmc_points: [{g: 0.9, albedo: 0.5}]}\n"
    )
    small.write_text(base)
    status, out = snakemake("--cores", "2", "--configfile", DEFAULT, small, env=env)
    assert status == 0, out
    lines = calls.read_text().splitlines()
    simulate = [line for line in lines if line.startswith("simulate")]
    assert len(simulate) == 4 * 2 + 2 * 3
    # Chunks of one point: same seed, distinct chunk index, photons summing to the total.
    chunks = [line for line in simulate if "--scene point --g=0 " in line]
    assert sorted(re.search(r"--chunk (\d+)", c).group(1) for c in chunks) == ["0", "1", "2"]
    assert sum(int(re.search(r"--photons (\d+)", c).group(1)) for c in chunks) == 100
    assert len({re.search(r"--seed (\d+)", c).group(1) for c in chunks}) == 1
    # emcee only at fit.mcmc_points (g = 0.9, albedo = 0.5 above), least squares elsewhere.
    # (the fit of all scattered light, for the summary's chi^2 maps, never runs emcee)
    fit_lines = [line for line in lines if line.startswith("fit ")]
    totals = [line for line in fit_lines if "--light total" in line]
    assert totals and all("--mcmc none" in line for line in totals)
    fits = {re.search(r"g[-0-9.e]+_a[0-9.e]+", line).group(0): line for line in fit_lines
            if "--light total" not in line}
    assert sorted(fits) == ["g0.9_a0.5", "g0.9_a0.9", "g0_a0.5", "g0_a0.9"]
    assert "--mcmc none" not in fits["g0.9_a0.5"]
    assert all("--mcmc none" in line for key, line in fits.items() if key != "g0.9_a0.5")
    assert all("--jobs 2" in line for line in fits.values())
    # Results laid out by scene, g and albedo.
    assert (outdir / "pencil" / "g0.9_a0.5" / "sim.h5").is_file()
    assert (outdir / "pencil" / "g0.9_a0.5" / "fits.h5").is_file()
    assert (outdir / "point" / "g0_a0.5" / "chunks" / "chunk2.h5").is_file()
    assert (outdir / "point" / "validation" / "g0.9").is_dir()
    assert (outdir / "summary").is_dir()

    # Finished: nothing to do.
    status, out = snakemake("-n", "--configfile", DEFAULT, small, env=env)
    assert status == 0, out
    assert "Nothing to be done" in out, out

    # One pencil g value changed: its points' jobs and the summary, nothing else.
    small.write_text(base.replace("g: [0.0, 0.9], albedo: [0.5, 0.9]", "g: [0.0, 0.6], albedo: [0.5, 0.9]"))
    status, out = snakemake("-n", "--configfile", DEFAULT, small, env=env)
    assert status == 0, out
    counts = job_counts(out)
    assert counts == {
        "simulate_chunk": 2 * 2,
        "merge": 2,
        "inspect": 2,
        "fit": 2,
        "fit_total": 2,
        "validate_pencil": 2,
        "summarize": 1,
        "all": 1,
        "total": 16,
    }, out
    assert "g0_a" not in "".join(line for line in out.splitlines() if line.startswith("    output:")), out


def _outputs(outdir: Path) -> dict[Path, tuple[int, bytes]]:
    """Every result file (not logs or benchmarks) with its mtime (ns) and contents."""
    skip = {outdir / "logs", outdir / "benchmarks"}
    return {p: (p.stat().st_mtime_ns, p.read_bytes()) for p in outdir.rglob("*")
            if p.is_file() and not any(p.is_relative_to(d) for d in skip)}


@pytest.mark.slow
def test_resume_after_kill(tmp_path, fake_cli):
    """A sweep killed mid-job (SIGKILL to snakemake and its jobs: a crash or a hard stop of the
    allocation) and started again: every output finished before the kill keeps its contents
    and mtime, the job that was running and those not yet started run, nothing else, and the
    sweep ends complete. The stand-in CLI takes 0.4 s per job and writes its output at the end,
    as the real commands do (atomically), so the kill falls inside a job."""
    env, calls = fake_cli
    env = {**env, "FAKE_SCATTERLIB_SLEEP": "0.4"}
    outdir = tmp_path / "results"
    small = tmp_path / "small.yaml"
    small.write_text(
        f"outdir: {outdir}\n"
        "pencil: {g: [0.0], albedo: [0.5], photons: 100, chunks: 3}\n"
        "point: {g: [0.0], albedo: [0.5], photons: 100, chunks: 3}\n"
        "convergence: {enabled: false}\nlobe_errors: {enabled: false}\nextremes: {enabled: false}\n"
        "render: {enabled: false}\n"
    )
    argv = [sys.executable, "-m", "snakemake", "--nolock", "--cores", "1", "--configfile",
            str(DEFAULT), str(small)]
    proc = subprocess.Popen(argv, cwd=ROOT, env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        deadline = time.monotonic() + 180
        while True:  # until 3 chunk files are done and a 4th simulate job is inside its sleep
            assert time.monotonic() < deadline and proc.poll() is None, "no kill point reached"
            lines = calls.read_text().splitlines() if calls.exists() else []
            chunks = list(outdir.rglob("chunk*.h5"))
            if len(chunks) >= 3 and lines and lines[-1].startswith("simulate"):
                target = Path(shlex.split(lines[-1])[shlex.split(lines[-1]).index("-o") + 1])
                if not (ROOT / target).exists() and not target.exists():
                    break
            time.sleep(0.02)
        os.killpg(proc.pid, signal.SIGKILL)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    killed = shlex.split(lines[-1])
    killed_target = killed[killed.index("-o") + 1]
    before = _outputs(outdir)
    n_first = len(lines)
    assert len([p for p in before if p.name.startswith("chunk")]) == len(chunks) >= 3
    assert not Path(killed_target).exists()

    status, out = snakemake("--cores", "2", "--configfile", DEFAULT, small, env=env,
                            timeout=300)
    assert status == 0, out
    after = _outputs(outdir)
    for path, (mtime, data) in before.items():
        assert after[path] == (mtime, data), f"{path} was rewritten"
    rerun = calls.read_text().splitlines()[n_first:]
    targets = set()
    for line in rerun:
        args = shlex.split(line)
        targets |= {str(Path(args[args.index(f) + 1])) for f in ("-o", "--out-dir", "--figures")
                    if f in args}
    assert killed_target in targets                        # the killed job ran again
    assert not targets & {str(p) for p in before}          # no finished one did
    simulate_again = [line for line in rerun if line.startswith("simulate")]
    assert len(simulate_again) == 6 - len(chunks)
    status, out = snakemake("-n", "--configfile", DEFAULT, small, env=env)
    assert status == 0 and "Nothing to be done" in out, out
