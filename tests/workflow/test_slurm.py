"""The SLURM profile (profiles/slurm): its dry run, and real runs on a single-node cluster.

- The dry-run tests need only the executor plugin (pyproject's `workflow` extra); they always run.
- Tests marked `slurm` need a running cluster (`sinfo` answers), e.g. the one-machine cluster of
  `bash scripts/slurm-local.sh start` (docs/workflow.md, "Trying the SLURM profile on one
  machine"); .ci/run starts it before the suite. Without one they skip, naming the command;
  with the environment variable CI set they fail instead: CI must have the cluster.
- `test_ci_sweep_through_slurm_matches_local` compares the reduced sweep run locally with the
  same sweep run through SLURM. It needs both outdirs (SCATTERLIB_WORKFLOW_RESULTS and
  SCATTERLIB_SLURM_RESULTS, set by .ci/run after both runs) and skips without them.

The comparison (`compare_outdirs`) is bitwise: same seeds must give the same tallies whichever
executor ran the job. Only values that measure wall-clock time are exempt (TIME_*), and paths
are compared after replacing one outdir by the other.
"""

from __future__ import annotations

import csv
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest
import yaml

ROOT = Path(__file__).resolve().parents[2]
PROFILE = ROOT / "profiles" / "slurm"
CI_CONFIG = ROOT / "config" / "ci.yaml"
DEFAULT_CONFIG = ROOT / "config" / "config.yaml"

# profiles/slurm on the one-machine cluster of scripts/slurm-local.sh, as in .ci/run and
# docs/workflow.md: profiles/slurm-local adds what that cluster needs (squeue for job states).
# (snakemake runs in the repository root; profiles are given as there.)
SLURM_LOCAL = ["--profile", "profiles/slurm-local", "--workflow-profile", "profiles/slurm"]

# Values that measure wall-clock time, not the computation; everything else must be equal.
TIME_ATTRS = {"created_utc", "trace_seconds", "fit_seconds", "mcmc_cpu_seconds",
              "created", "seconds", "paths_per_second", "samples_per_second"}  # (render: created..)
TIME_COLUMNS = {"seconds", "fom", "fom_median", "fom_ratio_to_best", "seconds_at_max",
                "seconds_median", "seconds_min", "seconds_max", "fom_min", "fom_max",
                "time_exponent", "error_exponent", "rank", "resolved_vs_next", "p_if_equal"}
# Figures whose axes are trace times (error against time, figure of merit).
TIME_FIGURES = {"convergence"}
# Outputs that are time-limited by design (renders stopped after so many seconds): their
# samples depend on the machine's speed at the time, so only their presence is compared.
TIME_LIMITED_DIRS = {("render", "convergence"), ("model", "render")}
# inspect's text: creation time, and collisions per second of the trace.
TIME_TEXT = [re.compile(r"created \S+"), re.compile(r"in [0-9.]+ s \([^)]*\)")]
# Bookkeeping of snakemake and of the runs, not outputs of the workflow.
SKIP_DIRS = {"logs", "benchmarks"}
SKIP_FILES = {".snakemake_timestamp", "report.html"}


# ---- comparison of two outdirs ----


def _h5_items(f: h5py.File) -> dict:
    """{name: object} of every group and dataset of an open HDF5 file, '/' included."""
    items = {"/": f}
    f.visititems(lambda name, obj: items.setdefault(name, obj))
    return items


def _same_value(a, b) -> bool:
    a, b = np.asarray(a), np.asarray(b)
    return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()


def _attr_value(f: h5py.File, key: str, value, swap):
    """An attribute in comparable form: text decoded (and its outdir swapped), object
    references of dimension scales resolved to the names they point to."""
    if key == "DIMENSION_LIST":  # per axis, the scales attached to a data set
        return [[f[ref].name for ref in refs] for refs in value]
    if key == "REFERENCE_LIST":  # per scale, the (data set, axis) pairs it is attached to
        return sorted((f[row["dataset"]].name, int(row["dimension"])) for row in value)
    if isinstance(value, bytes):
        value = value.decode()
    if isinstance(value, str):
        return swap(value)
    value = np.asarray(value)
    if value.dtype == object:
        return [_attr_value(f, key, v, swap) for v in value.ravel()]
    return value


def compare_h5(a: Path, b: Path, swap) -> list[str]:
    """Differences between two HDF5 files: object names and kinds, data sets' dtypes, shapes
    and bytes, every attribute (bitwise for numbers) except the TIME_ATTRS."""
    diffs = []
    with h5py.File(a, "r") as fa, h5py.File(b, "r") as fb:
        ia, ib = _h5_items(fa), _h5_items(fb)
        if set(ia) != set(ib):
            diffs.append(f"{a}: objects differ: {sorted(set(ia) ^ set(ib))}")
        for name in sorted(set(ia) & set(ib)):
            oa, ob = ia[name], ib[name]
            if type(oa) is not type(ob):
                diffs.append(f"{a}:{name}: {type(oa).__name__} against {type(ob).__name__}")
                continue
            if isinstance(oa, h5py.Dataset) and not _same_value(oa[()], ob[()]):
                diffs.append(f"{a}:{name}: data differ")
            keys_a, keys_b = set(oa.attrs) - TIME_ATTRS, set(ob.attrs) - TIME_ATTRS
            if keys_a != keys_b:
                diffs.append(f"{a}:{name}: attributes differ: {sorted(keys_a ^ keys_b)}")
            for key in sorted(keys_a & keys_b):
                va = _attr_value(fa, key, oa.attrs[key], swap)
                vb = _attr_value(fb, key, ob.attrs[key], lambda text: text)
                same = _same_value(va, vb) if isinstance(va, np.ndarray) else va == vb
                if not same:
                    diffs.append(f"{a}:{name}: attribute {key}: {va!r} against {vb!r}")
    return diffs


def compare_csv(a: Path, b: Path, swap) -> list[str]:
    ra = list(csv.DictReader(swap(a.read_text()).splitlines()))
    rb = list(csv.DictReader(b.read_text().splitlines()))
    if len(ra) != len(rb) or (ra and set(ra[0]) != set(rb[0])):
        return [f"{a}: rows or columns differ"]

    def key(row):  # rows in the order of their other columns (a ranking by time reorders them)
        return tuple(v for k, v in row.items() if k not in TIME_COLUMNS)

    ra, rb = sorted(ra, key=key), sorted(rb, key=key)
    return [f"{a}: row {i} column {k}: {x[k]!r} against {y[k]!r}"
            for i, (x, y) in enumerate(zip(ra, rb)) for k in x
            if k not in TIME_COLUMNS and x[k] != y[k]]


def compare_text(a: Path, b: Path, swap) -> list[str]:
    def clean(text):
        for pattern in TIME_TEXT:
            text = pattern.sub("<time>", text)
        return text.splitlines()

    la, lb = clean(swap(a.read_text())), clean(b.read_text())
    if len(la) != len(lb):
        return [f"{a}: {len(la)} lines against {len(lb)}"]
    return [f"{a}: line {i + 1}: {x!r} against {y!r}" for i, (x, y) in enumerate(zip(la, lb)) if x != y]


def compare_pdf(a: Path, b: Path, swap) -> list[str]:
    # matplotlib stamps each PDF with its creation date; the drawing itself must match.
    date = re.compile(rb"/CreationDate \(D:[^)]*\)")
    same = date.sub(b"", a.read_bytes()) == date.sub(b"", b.read_bytes())
    return [] if same else [f"{a}: PDF content differs"]


def compare_bytes(a: Path, b: Path, swap) -> list[str]:
    return [] if a.read_bytes() == b.read_bytes() else [f"{a}: bytes differ"]


COMPARE = {".h5": compare_h5, ".csv": compare_csv, ".txt": compare_text, ".pdf": compare_pdf}


def output_files(outdir: Path) -> set[Path]:
    """Every output of a run under outdir, relative to it (logs and benchmarks left out)."""
    return {
        p.relative_to(outdir) for p in outdir.rglob("*")
        if p.is_file() and p.name not in SKIP_FILES
        and p.relative_to(outdir).parts[0] not in SKIP_DIRS
    }


def compare_outdirs(local: Path, other: Path, local_name: str, other_name: str) -> tuple[list[str], int]:
    """Differences between the outputs of two runs, and the number of files compared.

    Paths written into the files (e.g. a fit's source file) name the run's outdir:
    `local_name` and `other_name` are those outdirs as the runs spelt them.
    """
    def swap(text: str) -> str:
        return text.replace(other_name, local_name)

    files_a, files_b = output_files(local), output_files(other)
    diffs = [f"only in {local}: {p}" for p in sorted(files_a - files_b)]
    diffs += [f"only in {other}: {p}" for p in sorted(files_b - files_a)]
    compared = 0
    for rel in sorted(files_a & files_b):
        if rel.suffix in (".png", ".pdf") and rel.stem in TIME_FIGURES:
            continue
        if rel.parts[:2] in TIME_LIMITED_DIRS:
            continue
        compare = COMPARE.get(rel.suffix, compare_bytes)
        # compare(a, b, swap): swap rewrites names in the OTHER run's text to the local names
        diffs += compare(other / rel, local / rel, swap)
        compared += 1
    return diffs, compared


# ---- helpers ----


def run_snakemake(*args, timeout=600):
    """snakemake in the repository root, with this interpreter's scripts (`scatterlib`) first on
    PATH: the jobs, local or on SLURM, inherit it."""
    env = {**os.environ, "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}"}
    proc = subprocess.run(
        [sys.executable, "-m", "snakemake", "--nolock", *map(str, args)],
        cwd=ROOT, capture_output=True, text=True, timeout=timeout, env=env,
    )
    return proc.returncode, proc.stdout + proc.stderr


def load_config(*paths):
    """Config as snakemake sees it: later files update earlier ones key by key."""
    config = {}
    for path in paths:
        for key, value in (yaml.safe_load(Path(path).read_text()) or {}).items():
            if isinstance(value, dict) and isinstance(config.get(key), dict):
                config[key] = {**config[key], **value}
            else:
                config[key] = value
    return config


def dry_run_jobs(output: str) -> list[dict]:
    """Every job block of a dry run: rule, threads (1 unless printed) and resources."""
    jobs = []
    for block in re.split(r"\n(?=\[[^\]]+\]\nrule \w+:)", output):
        m = re.search(r"^rule (\w+):", block, re.M)
        r = re.search(r"^\s+resources: (.*)$", block, re.M)
        if not m or not r:
            continue
        resources = dict(item.split("=", 1) for item in r.group(1).split(", "))
        t = re.search(r"^\s+threads: (\d+)$", block, re.M)
        jobs.append({"rule": m.group(1), "threads": int(t.group(1)) if t else 1, **resources})
    return jobs


# ---- the comparison itself ----


def _write_run(outdir: Path, name: str, **change):
    """A miniature outdir: one HDF5 file with a dimension scale, a table, a text, a figure."""
    (outdir / "pencil").mkdir(parents=True)
    with h5py.File(outdir / "pencil" / "sim.h5", "w") as f:
        rho = f.create_dataset("rho", data=np.array([0.25, 0.75]))
        rho.make_scale("rho")
        data = np.array([1.0, 2.0]) if "data" not in change else change["data"]
        ds = f.create_dataset("fluence", data=data)
        ds.dims[0].attach_scale(rho)
        ds.attrs["units"] = change.get("units", "mfp^-2")
        f.attrs["seed"] = 1
        f.attrs["source_file"] = f"{name}/pencil/sim.h5"
        f.attrs["created_utc"] = change.get("created", "2026-01-01T00:00:00+00:00")
        f.attrs["trace_seconds"] = change.get("seconds", 1.5)
    (outdir / "pencil" / "table.csv").write_text(
        f"file,photons,seconds\n{name}/pencil/sim.h5,{change.get('photons', 100)},{change.get('seconds', 1.5)}\n")
    (outdir / "pencil" / "sim.inspect.txt").write_text(
        f"file: {name}/pencil/sim.h5, created {change.get('created', '2026')}\n"
        f"tracing: 10 collisions in {change.get('seconds', 1.5)} s (7 collisions/s)\n")
    (outdir / "pencil" / "figure.png").write_bytes(change.get("png", b"\x89PNG same"))
    (outdir / "logs").mkdir()
    (outdir / "logs" / "x.log").write_text(change.get("log", "log"))


PLANTED = {
    "flipped_bit": ({"data": np.array([1.0, np.nextafter(2.0, 3.0)])}, "fluence: data differ"),
    "wrong_dtype": ({"data": np.array([1.0, 2.0], dtype=np.float32)}, "fluence: data differ"),
    "attribute": ({"units": "mfp^-1"}, "attribute units"),
    "table_cell": ({"photons": 101}, "column photons"),
    "figure": ({"png": b"\x89PNG other"}, "figure.png: bytes differ"),
}


@pytest.mark.parametrize("name", sorted(PLANTED))
def test_comparison_finds_planted_difference(name, tmp_path):
    """compare_outdirs reports a one-bit change of a tally, a dtype, an attribute, a table cell
    and a figure; it passes runs that differ only in times, logs and their outdir's name."""
    change, message = PLANTED[name]
    _write_run(tmp_path / "a", "runs/a")
    _write_run(tmp_path / "b", "runs/b", created="2027-02-02T00:00:00+00:00", seconds=9.25, log="other")
    diffs, compared = compare_outdirs(tmp_path / "a", tmp_path / "b", "runs/a", "runs/b")
    assert (diffs, compared) == ([], 4)
    _write_run(tmp_path / "c", "runs/b", **change)
    diffs, _ = compare_outdirs(tmp_path / "a", tmp_path / "c", "runs/a", "runs/b")
    assert len(diffs) == 1 and message in diffs[0], diffs


def test_comparison_finds_missing_file_and_scale(tmp_path):
    _write_run(tmp_path / "a", "a")
    _write_run(tmp_path / "b", "a")
    (tmp_path / "b" / "pencil" / "table.csv").unlink()
    with h5py.File(tmp_path / "b" / "pencil" / "sim.h5", "a") as f:
        f["fluence"].dims[0].detach_scale(f["rho"])
    diffs, _ = compare_outdirs(tmp_path / "a", tmp_path / "b", "a", "a")
    assert any("only in" in d and "table.csv" in d for d in diffs), diffs
    assert any("attribute" in d and "LIST" in d for d in diffs), diffs


# ---- the dry run ----


def test_profile_selects_the_slurm_plugin():
    """With profiles/slurm the SLURM executor plugin is loaded and parses its settings: a bad
    setting of it stops even a dry run, which the local profile ignores."""
    import snakemake_executor_plugin_slurm  # noqa: F401 - installed with the workflow extra

    bad = ["--slurm-status-command", "no-such-command"]
    status, out = run_snakemake("-n", "--workflow-profile", "profiles/slurm", "--configfile", CI_CONFIG, *bad)
    assert status != 0, out
    assert "Invalid status command" in out, out
    status, out = run_snakemake("-n", "--configfile", CI_CONFIG, *bad)
    assert status == 0, out


def test_dry_run_plans_every_job_with_its_resources(tmp_path):
    """`snakemake --dry-run --workflow-profile profiles/slurm` plans the whole reduced sweep;
    every job carries its rule's memory and wall time from the config (what the plugin turns
    into sbatch --mem and --time), and a rule without its own resources carries the profile's
    default-resources. Each config step gets distinct values, so a rule that took another step's
    resources, or the profile's default over its own, fails."""
    steps = sorted(load_config(DEFAULT_CONFIG)["resources"])
    distinct = {s: {"threads": 1, "mem_mb": 1001 + i, "runtime": 11 + i} for i, s in enumerate(steps)}
    extra = tmp_path / "resources.yaml"
    # the render jobs take theirs from the config's render section
    render = {"threads": 1, "mem_mb": 1901, "runtime": 91}
    extra.write_text(yaml.safe_dump({"resources": distinct, "render": render}))
    status, out = run_snakemake("--dry-run", "--forceall", "--workflow-profile", "profiles/slurm",
                                "--configfile", CI_CONFIG, extra)
    assert status == 0, out
    assert "Using workflow specific profile profiles/slurm" in out, out
    jobs = dry_run_jobs(out)
    total = int(re.search(r"^total\s+(\d+)$", out, re.M).group(1))
    assert len(jobs) == total, out
    by_values = {(r["mem_mb"], r["runtime"]): s for s, r in distinct.items()}
    by_values[(render["mem_mb"], render["runtime"])] = "render"
    profile = yaml.safe_load((PROFILE / "config.yaml").read_text())["default-resources"]
    step_of = {}
    for job in jobs:
        key = (int(job["mem_mb"]), int(job["runtime"]))
        if job["rule"] == "all":  # no resources of its own: the profile's defaults
            assert key == (profile["mem_mb"], profile["runtime"]), job
            continue
        assert key in by_values, f"{job['rule']}: resources {key} are no step's of the config"
        step_of.setdefault(job["rule"], set()).add(by_values[key])
    assert all(len(s) == 1 for s in step_of.values()), step_of
    expected = {"simulate_chunk": "simulate", "merge": "merge", "inspect": "inspect", "fit": "fit",
                "validate_pencil": "validate", "validate_point": "validate",
                "summarize": "summarize", "convergence_simulate": "convergence",
                "render": "render", "render_convergence_run": "render"}
    assert {r: step_of[r].pop() for r in expected} == expected


# ---- a real cluster ----


@pytest.fixture(scope="module")
def cluster():
    """A SLURM cluster that answers sinfo with an idle (or busy) node; skip or fail without."""
    start = "bash scripts/slurm-local.sh install && bash scripts/slurm-local.sh start"
    if not shutil.which("sinfo") or not shutil.which("sbatch"):
        msg = f"SLURM is not installed (Debian/Ubuntu, as root: {start})"
    else:
        proc = subprocess.run(["sinfo", "--noheader", "--format", "%t"],
                              capture_output=True, text=True, timeout=30)
        states = proc.stdout.split()
        if proc.returncode == 0 and any(s.rstrip("*") in ("idle", "mix", "alloc") for s in states):
            return
        said = (proc.stderr.strip().splitlines() or [f"node states {states}"])[-1]
        msg = f"no SLURM cluster answers sinfo ({said}); start one: {start}"
    if os.environ.get("CI"):
        pytest.fail(f"{msg}; CI must have one (.ci/run starts it)")
    pytest.skip(msg)


# Distinct resources per step, so that a job given another step's values (or the profile's
# defaults) is noticed; two threads for the merge (which does not use them) where the node has
# two CPUs, while the chunks run side by side.
SMALL_RESOURCES = {
    "simulate": {"threads": 1, "mem_mb": 1500, "runtime": 7},
    "merge": {"threads": min(2, os.cpu_count() or 1), "mem_mb": 1200, "runtime": 8},
    "inspect": {"threads": 1, "mem_mb": 900, "runtime": 9},
}
STEP_OF_RULE = {"simulate_chunk": "simulate", "merge": "merge", "inspect": "inspect"}


def small_config(tmp_path, outdir) -> Path:
    """One pencil point in two chunks, its merge and inspect; one point-scene point whose two
    chunks fail (a negative bin count: `scatterlib simulate` exits 2); nothing else."""
    cfg = {
        "outdir": str(outdir),
        "pencil": {"g": [0.9], "albedo": [0.5], "photons": 4000, "chunks": 2,
                   "set": {"grid.n_rho": 4, "grid.n_z": 6}},
        "point": {"g": [0.5], "albedo": [0.5], "photons": 100, "chunks": 2,
                  "set": {"grid.n_r": -4}},
        "fit": {"enabled": False},
        "validate": {"enabled": False},
        "summarize": {"enabled": False},
        "convergence": {"enabled": False},
        "lobe_errors": {"enabled": False},
        "extremes": {"enabled": False},
        "render": {"enabled": False},
        "model": {"enabled": False},
        "resources": SMALL_RESOURCES,
    }
    path = tmp_path / f"{Path(outdir).name}.yaml"
    path.write_text(yaml.safe_dump(cfg))
    return path


def slurm_jobs(run_id: str) -> list[dict]:
    """The jobs of one snakemake run as squeue keeps them (finished ones for MinJobAge)."""
    out = subprocess.run(
        ["squeue", "--states=all", "--noheader", "--name", run_id, "--format", "%i|%T|%k|%C|%m|%l"],
        capture_output=True, text=True, check=True, timeout=30,
    ).stdout
    keys = ["id", "state", "comment", "cpus", "mem", "time"]
    jobs = [dict(zip(keys, line.split("|"))) for line in out.splitlines() if line.strip()]
    for job in jobs:  # comment: rule_<rule>_wildcards_<values> (rule_<rule> without wildcards)
        job["rule"] = re.match(r"rule_(\w+?)(?:_wildcards_|$)", job["comment"]).group(1)
    return jobs


def minutes(limit: str) -> float:
    """squeue's time limit, [D-]HH:MM:SS or MM:SS, in minutes."""
    days, _, hms = limit.rpartition("-")
    h, m, s = ([0, 0, 0] + [int(x) for x in hms.split(":")])[-3:]
    return int(days or 0) * 1440 + h * 60 + m + s / 60


@pytest.mark.slurm
def test_slurm_run_matches_local_and_reports_failures(cluster, tmp_path):
    """A small sweep through profiles/slurm on the cluster and the same locally. Through SLURM:
    every job is submitted with its rule's CPUs, memory and time limit from the config; the
    pencil jobs complete; the point scene's chunks, which exit non-zero, are seen as FAILED
    (through squeue) and fail the run (after the independent jobs, keep-going), instead of
    being taken for finished or waited for forever. Both runs leave the same files, bit for bit."""
    slurm_out, local_out = tmp_path / "slurm", tmp_path / "local"
    status, out = run_snakemake(*SLURM_LOCAL, "--retries", "0",
                                "--configfile", CI_CONFIG, small_config(tmp_path, slurm_out))
    assert status != 0, out
    failed = re.findall(r"SLURM-job '(\d+)' failed, SLURM status is: 'FAILED'", out)
    run_id = re.search(r"SLURM run ID: (\S+)", out).group(1)
    status_local, out_local = run_snakemake("--cores", "2", "--configfile", CI_CONFIG,
                                            small_config(tmp_path, local_out))
    assert status_local != 0, out_local

    jobs = slurm_jobs(run_id)
    assert sorted(j["rule"] for j in jobs) == ["inspect", "merge"] + ["simulate_chunk"] * 4, jobs
    for job in jobs:
        r = SMALL_RESOURCES[STEP_OF_RULE[job["rule"]]]
        assert (int(job["cpus"]), job["mem"], minutes(job["time"])) == (
            r["threads"], f"{r['mem_mb']}M", r["runtime"]), job
        point = "_wildcards_point_" in job["comment"]
        assert job["state"] == ("FAILED" if point else "COMPLETED"), job
        assert (job["id"] in failed) == point, (job, failed)

    assert (slurm_out / "pencil" / "g0.9_a0.5" / "sim.inspect.txt").is_file(), out
    assert not (slurm_out / "point" / "g0.5_a0.5" / "chunks" / "chunk0.h5").exists()
    diffs, compared = compare_outdirs(local_out, slurm_out, str(local_out), str(slurm_out))
    assert compared == len(output_files(local_out)) == 4  # two chunks, sim.h5, inspect text
    assert not diffs, "\n".join(diffs)


SWEEP_LOCAL = os.environ.get("SCATTERLIB_WORKFLOW_RESULTS")
SWEEP_SLURM = os.environ.get("SCATTERLIB_SLURM_RESULTS")


@pytest.mark.slurm
@pytest.mark.ci_may_skip  # .ci/run runs it after both sweeps, with the variables set
@pytest.mark.skipif(not (SWEEP_LOCAL and SWEEP_SLURM),
                    reason="set SCATTERLIB_WORKFLOW_RESULTS and SCATTERLIB_SLURM_RESULTS to the "
                           "outdirs of the reduced sweep run locally and through SLURM (.ci/run does)")
def test_ci_sweep_through_slurm_matches_local():
    """The reduced CI sweep through profiles/slurm made the same files as the local run: every
    HDF5 data set and attribute bit for bit, tables, texts and figures too (time values apart)."""
    local, other = ROOT / SWEEP_LOCAL, ROOT / SWEEP_SLURM
    assert local.is_dir() and other.is_dir(), (local, other)
    diffs, compared = compare_outdirs(local, other, SWEEP_LOCAL.rstrip("/"), SWEEP_SLURM.rstrip("/"))
    # every simulation (chunks, merged, studies), fit, figure and table of the sweep
    assert compared >= 200, compared
    assert not diffs, "\n".join(diffs[:50])
