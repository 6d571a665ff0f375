"""The convergence and extreme-case studies (scatterlib study ...) on small runs."""

import csv
import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from scatterlib.cli import main
from scatterlib.io import write_result
from scatterlib.studies import convergence as cv
from scatterlib.studies import extremes as ex
from tests.conftest import simulate


# ---- error bars of the study's reference problem, against the exact fluence ----
#
# Point scene, g = 0, albedo = 0.9, K = 20 shells to 4 mfp, traced R = 32 times with
# N = 10_000 photons on independent random streams (chunk r of one seed) and once with 16 N.
# For one run, with d_k the relative deviation of shell k from the exact fluence and e_k its
# relative error bar, the study reports rms_dev and rms_err; their squared ratio
#     q = sum_k d_k^2 / sum_k e_k^2
# has mean 1 if the values are unbiased and the error bars right (to O(cv^2) ~ 0.5 %, with cv
# the relative scatter of sum_k e_k^2 below). Its spread is that of a weighted chi^2 of
# correlated shells (neighbouring shells share photons: measured correlation of the z-scores
# ~0.2 between neighbours, about 12 effective shells of 20, sd(q) ~ 0.3). The correlation is
# not modelled: the R runs are independent, so the mean of their q is tested against 1 with
# its standard error from their own scatter (one-sample t test, R - 1 = 31 degrees of
# freedom; q is skewed but the mean of 32 is close to normal). A 20 % error-bar bias moves
# the mean to 1/1.2^2 = 0.69 or 1/0.8^2 = 1.56, more than 5 standard errors (~0.05).
R_RUNS, N_SMALL = 32, 10_000
# Two-sided false-alarm rate of each test below.
FALSE_ALARM = 1e-3
POINT = dict(scene="point", g=0.0, albedo=0.9, seed=61, threads=1,
             grid={"n_r": 20, "r_max": 4.0})


def _replicas():
    return [cv.study_point(f"r{r}", simulate(photons=N_SMALL, chunk=r, **POINT))
            for r in range(R_RUNS)]


def _t_quantile(dof: int) -> float:
    from scipy.stats import t

    return float(t.ppf(1 - FALSE_ALARM / 2, dof))


def test_convergence_deviations_match_error_bars():
    q = np.array([(p.rms_dev / p.rms_err) ** 2 for p in _replicas()])
    se = q.std(ddof=1) / np.sqrt(R_RUNS)
    assert abs(q.mean() - 1.0) < _t_quantile(R_RUNS - 1) * se, (q.mean(), se)


# The error bars shrink as N^-1/2: rms_err^2 at N, averaged over the R runs, is 16 times
# rms_err^2 of the one run with 16 N (a stream none of the R runs uses). Each rms_err^2 is an
# average over the shells of batch-means variances from B = 32 batches. One bin's estimate
# scatters by sqrt(2 / (B - 1)) = 25 % relative (Gaussian batch means); the average over the
# 20 correlated shells scatters by c, between 25 % / sqrt(20) = 5.7 % (independent shells)
# and 25 % (fully correlated). c is estimated from the R runs themselves (sample relative sd
# of their rms_err^2; measured ~7 %, i.e. ~3.4 % in rms_err), and applies to the 16 N run too
# (same batch count and shells; its larger batches are closer to Gaussian, which can only
# shrink its scatter). So ln(ratio) has sd c * sqrt(1/R + 1) and is tested at the t quantile
# of R - 1 degrees of freedom (the estimate of c): a bound of ~26 % in rms_err^2, ~13 % in
# the error-bar ratio 4. An error bar falling as N^-0.4 instead of N^-0.5 (ratio 16^0.4 =
# 3.0 instead of 4) fails it.
def test_error_bars_shrink_as_inverse_sqrt_photons():
    small = np.array([p.rms_err ** 2 for p in _replicas()])
    big = cv.study_point("big", simulate(photons=16 * N_SMALL, chunk=R_RUNS, **POINT))
    c = small.std(ddof=1) / small.mean()
    log_ratio = np.log(small.mean() / 16 / big.rms_err ** 2)
    bound = _t_quantile(R_RUNS - 1) * c * np.sqrt(1 / R_RUNS + 1)
    assert abs(log_ratio) < bound, (log_ratio, bound, c)
    assert big.fom > 0


# ---- the study's tables, recomputed from the run files ----


def _run_table_rows(out):
    return {(r["scene"], r["backend"], r["estimator"], r["weighting"]): r
            for r in csv.DictReader(open(out / "figure_of_merit.csv"))}


def test_study_cli_writes_tables_and_figures(tmp_path):
    """The CLI's tables equal what the run files give: each FOM 1/(rms_err^2 t) from the file's
    own errors and trace time, the medians and ranges over the repeats, the table's photon
    count, the ranks, the resolved flags, and the law table's medians and exponents."""
    from scatterlib.io import read_result
    from scatterlib.theory import fluence_exact, shell_average

    files = {}
    grid = {"n_r": 10, "r_max": 4.0}
    for est, counts in (("collision", (5_000, 20_000)), ("track-length", (5_000, 20_000))):
        for n in counts:
            for r in range(3):
                res = simulate(scene="point", g=0.0, albedo=0.9, photons=n, seed=63, chunk=r,
                               estimator=est, grid=grid)
                path = write_result(tmp_path / f"p_{est}_{n}_r{r}.h5", res)
                files[("point", est, n, r)] = str(path)
    for r in range(3):
        res = simulate(scene="pencil", g=0.9, albedo=0.9, photons=5_000, seed=64, chunk=r,
                       grid={"n_theta": 2, "n_phi": 2})
        files[("pencil", "collision", 5_000, r)] = str(write_result(tmp_path / f"c{r}.h5", res))
    out = tmp_path / "out"
    assert main(["study", "convergence", *files.values(), "--out-dir", str(out)]) == 0

    # FOM of every point-scene file from its own fluence errors and trace time
    fom = {}
    exact = shell_average(lambda x: fluence_exact(x, 0.9, 0.0), np.linspace(0.0, 4.0, 11))
    for (scene, est, n, r), path in files.items():
        if scene != "point":
            continue
        res = read_result(path)
        assert np.allclose(res.axes["r"].edges, np.linspace(0.0, 4.0, 11))
        rms_err = np.sqrt(np.mean((res.tallies["fluence"].errors / exact) ** 2))
        fom[(est, n, r)] = 1.0 / (rms_err ** 2 * res.attrs["trace_seconds"])
    rows = _run_table_rows(out)
    assert set(rows) == {("point", "numba", "collision", "implicit"),
                         ("point", "numba", "track-length", "implicit"),
                         ("pencil", "numba", "collision", "implicit")}
    point = sorted((r for r in rows.values() if r["scene"] == "point"),
                   key=lambda r: int(r["rank"]))
    for row in point:
        # the table count is the larger of the two counts both point methods share
        assert int(row["photons"]) == 20_000 and int(row["repeats"]) == 3
        v = [fom[(row["estimator"], 20_000, r)] for r in range(3)]
        for key, want in (("fom_median", np.median(v)), ("fom_min", min(v)),
                          ("fom_max", max(v))):
            assert float(row[key]) == pytest.approx(want, rel=1e-5), key
    # ranks follow the medians; resolved = disjoint ranges, at 3 repeats each p = 2/C(6,3)
    best, nxt = point
    assert float(best["fom_median"]) >= float(nxt["fom_median"])
    assert float(best["p_if_equal"]) == pytest.approx(0.1)
    disjoint = float(best["fom_min"]) > float(nxt["fom_max"])
    assert best["resolved_vs_next"] == ("yes" if disjoint else "no")
    assert nxt["resolved_vs_next"] == "" and rows[("pencil", "numba", "collision",
                                                   "implicit")]["resolved_vs_next"] == ""
    assert float(nxt["fom_ratio_to_best"]) == pytest.approx(
        float(nxt["fom_median"]) / float(best["fom_median"]), rel=1e-5)

    # the law: the point methods, traced at two counts; medians and exponents from the files
    law = list(csv.DictReader(open(out / "law.csv")))
    assert [(r["scene"], r["estimator"], int(r["photons"])) for r in law] == [
        ("point", est, n) for est in ("collision", "track-length") for n in (5_000, 20_000)]
    for est, first, second in (("collision", *law[:2]), ("track-length", *law[2:])):
        t = {n: np.median([read_result(files[("point", est, n, r)]).attrs["trace_seconds"]
                           for r in range(3)]) for n in (5_000, 20_000)}
        assert float(first["seconds_median"]) == pytest.approx(t[5_000], rel=1e-5)
        assert float(second["seconds_median"]) == pytest.approx(t[20_000], rel=1e-5)
        assert first["time_exponent"] == ""
        assert float(second["time_exponent"]) == pytest.approx(
            np.log(t[20_000] / t[5_000]) / np.log(4), rel=1e-4)
    runs = list(csv.DictReader(open(out / "convergence_runs.csv")))
    assert len(runs) == len(files) and {int(r["repeat"]) for r in runs} == {0, 1, 2}
    assert (out / "convergence.png").stat().st_size > 10_000

    assert main(["study", "extremes", *list(files.values())[:2], "--out-dir", str(out)]) == 0
    rows = list(csv.DictReader(open(out / "extremes.csv")))
    assert all(r["all_finite"] == "True" for r in rows)
    assert (out / "extremes.png").exists()


def _synthetic(method, foms, scene="point", photons=1000):
    return [cv.Point(f"{method}{r}", scene, 0.0, 0.9, "numba", method, "implicit", photons, r,
                     1.0, 0.01, 0.01, f) for r, f in enumerate(foms)]


def test_ranking_is_resolved_only_where_ranges_are_disjoint_and_unlikely_by_chance():
    """Ranks follow the median FOM; 'yes' needs disjoint min-max ranges and p = 2/C(2n, n) <= 0.1:
    disjoint ranges at 3 repeats each (p = 0.1) are resolved, overlapping ones are not, and
    disjoint ranges at 3 and 2 repeats (p = 2/C(5, 2) = 0.2) are not either."""
    points = (_synthetic("a", [10.0, 12.0, 11.0]) + _synthetic("b", [5.0, 7.0, 6.0])
              + _synthetic("c", [4.0, 6.5, 8.0]) + _synthetic("d", [0.5, 1.5])
              + _synthetic("e", [3.0, 2.0, 2.5]))
    rows = cv.method_table(points)
    assert [r["estimator"] for r in rows] == ["a", "c", "b", "e", "d"]
    assert [r["rank"] for r in rows] == [1, 2, 3, 4, 5]
    assert [r["resolved_vs_next"] for r in rows] == ["yes", "no", "yes", "no", ""]
    assert [r["p_if_equal"] for r in rows[:4]] == pytest.approx([0.1, 0.1, 0.1, 0.2])
    assert (rows[0]["fom_median"], rows[0]["fom_min"], rows[0]["fom_max"]) == (11.0, 10.0, 12.0)
    assert rows[1]["fom_ratio_to_best"] == pytest.approx(6.5 / 11.0)


def test_study_cli_needs_a_shared_photon_count(tmp_path, capsys):
    """Methods with no photon count in common cannot be ranked: one error line, exit 2,
    nothing written."""
    files = []
    for est, n in (("collision", 2_000), ("track-length", 3_000)):
        res = simulate(scene="point", g=0.0, albedo=0.9, photons=n, seed=67, estimator=est,
                       grid={"n_r": 5, "r_max": 2.0})
        files.append(str(write_result(tmp_path / f"{est}.h5", res)))
    out = tmp_path / "out"
    assert main(["study", "convergence", *files, "--out-dir", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1] == ("scatterlib: error: the point scene's methods share no photon count: "
                       "nothing to rank")
    assert not out.exists()


def test_extremes_row_flags_albedo_one():
    res = simulate(scene="pencil", g=0.99, albedo=1.0, photons=500, seed=65, cutoff_radius=20.0,
                   grid={"n_theta": 4, "n_phi": 4})
    row = ex.study_row("x", res)
    assert row["all_finite"] and not row["moments_checked"]
    assert row["escaped"] == pytest.approx(1.0)
    assert row["cutoff_fluence_bias_1mfp"] < 0
    assert np.isfinite(row["fluence_axis_z1"]) and row["fluence_axis_z1"] > 0


def test_lobe_errors_shrink_with_photons(tmp_path):
    """LSQ errors of the lobe parameters in two bins fall roughly as N^-1/2: 16x the photons
    must shrink every error by a factor within [2, 8] (4 expected; loose because each error is
    itself a noisy estimate). The fits take all scattered light (`--light total`): fitted to the
    multiply scattered light alone, SG's log_mu error in bin (0, 1) fell 19x (0.143 -> 0.0075)
    for 16x the photons, the 2e4-photon fit of a model that does not describe that light near
    the axis being outside the Gaussian regime (the other 9 ratios 3.5-7.8); that is a finding
    about the model, reported with the study, not a check of the study's mechanics. Likewise the
    law is checked on the clean fits (status 0 at both photon counts: settled weights, no flag);
    a fit flagged one_step_weights (re-weighting found no fixed point: no single lobe describes
    that bin's light, here SG in bin (1, 1) with the once-scattered ridge) is a fit whose optimum
    itself moves with the photon count (SG log_lambda 1.42 -> 1.21, error ratio 8.5), so the
    N^-1/2 law is not its to obey; the study must report its status, which is checked."""
    grid = {"rho_max": 1.0, "n_rho": 2, "z_min": 0.0, "z_max": 2.0, "n_z": 2,
            "n_theta": 18, "n_phi": 12}
    fits = []
    for n in (20_000, 320_000):
        sim = write_result(tmp_path / f"s{n}.h5", simulate(scene="pencil", g=0.9, albedo=0.5,
                                                           photons=n, seed=66, grid=grid))
        fit = tmp_path / f"f{n}.h5"
        assert main(["fit", str(sim), "-o", str(fit), "--mcmc", "none", "--variants", "fixed",
                     "--light", "total", "--jobs", "1", "-q"]) == 0
        fits.append(str(fit))
    out = tmp_path / "le"
    assert main(["study", "lobe-errors", *fits, "--bin", "0,1", "--bin", "1,1",
                 "--out-dir", str(out)]) == 0
    rows = list(csv.DictReader(open(out / "lobe_errors.csv")))
    by, status = {}, {}
    for r in rows:
        key = (r["model"], r["param"], r["i_rho"])
        by.setdefault(key, {})[int(r["photons"])] = float(r["lsq_err"])
        status.setdefault(key, set()).add(int(r["status"]))
    assert len(by) == 10
    clean = [k for k in by if status[k] == {0}]
    assert len(clean) >= 5, status  # the law is checked on most of the fits, not on none
    ratios = [by[k][20_000] / by[k][320_000] for k in clean]
    assert all(2 < q < 8 for q in ratios), ratios
    assert (out / "lobe_errors.png").exists()


# ---- the workflow's timed runs have the machine to themselves ----

# A stand-in for the scatterlib CLI that records when each call ran (wall clock, after its
# start-up and before its exit) and creates the files the call would write.
TIMING_STAND_IN = textwrap.dedent(
    """\
    #!{python}
    import json, sys, time
    from pathlib import Path

    start = time.time()
    args = sys.argv[1:]
    if args[0] == "simulate":
        time.sleep(0.4)
    if "-o" in args:
        out = Path(args[args.index("-o") + 1])
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text("stand-in")
    if "--out-dir" in args:
        out = Path(args[args.index("--out-dir") + 1])
        out.mkdir(parents=True, exist_ok=True)
        for name in ("figure_of_merit.csv", "convergence_runs.csv", "law.csv",
                     "convergence.png"):
            (out / name).write_text("stand-in")
    with open({calls!r}, "a") as log:
        log.write(json.dumps({{"args": args, "start": start, "end": time.time()}}) + "\\n")
    """
)


def test_timed_runs_have_the_machine_to_themselves(tmp_path):
    """A real (stand-in) run on 3 cores: while a timed convergence run runs, no other job
    does, although the sweep's chunks do run side by side; each timed run traces with all 3
    threads."""
    root = Path(__file__).resolve().parents[2]
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    calls = tmp_path / "calls.jsonl"
    exe = bin_dir / "scatterlib"
    exe.write_text(TIMING_STAND_IN.format(python=sys.executable, calls=str(calls)))
    exe.chmod(0o755)
    small = tmp_path / "small.yaml"
    small.write_text(
        f"outdir: {tmp_path / 'results'}\n"
        "pencil: {g: [0.0], albedo: [0.5], photons: 100, chunks: 3}\n"
        "point: {g: [0.0], albedo: [0.5], photons: 100, chunks: 3}\n"
        "fit: {enabled: false}\nvalidate: {enabled: false}\nsummarize: {enabled: false}\n"
        "lobe_errors: {enabled: false}\nextremes: {enabled: false}\nrender: {enabled: false}\n"
        "convergence: {backends: [numba], estimators: [collision], weightings: [implicit],"
        " photons: 100, repeats: 2, law: {methods: [{backend: numba, estimator: collision,"
        " weighting: implicit}], photons: [50, 100], repeats: 2}}\n"
    )
    env = {**os.environ, "PATH": f"{bin_dir}{os.pathsep}{os.environ['PATH']}"}
    proc = subprocess.run(
        [sys.executable, "-m", "snakemake", "--nolock", "--cores", "3",
         "--configfile", root / "config" / "config.yaml", small],
        cwd=root, env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    jobs = [json.loads(line) for line in calls.read_text().splitlines()]

    def timed(job):
        return "/convergence/" in job["args"][job["args"].index("-o") + 1] \
            if "-o" in job["args"] else False

    def overlap(a, b):
        return a["start"] < b["end"] and b["start"] < a["end"]

    runs = [j for j in jobs if timed(j)]
    others = [j for j in jobs if not timed(j)]
    assert len(runs) == 2 * 4 and len(others) == 6 + 2 + 2 + 1  # chunks, merges, inspects, study
    for run in runs:
        assert run["args"][run["args"].index("--threads") + 1] == "3"
        beside = [j["args"][:3] for j in jobs if j is not run and overlap(run, j)]
        assert not beside, (run["args"], beside)
    # the check has teeth: without the exclusive hold, jobs do share the machine
    chunks = [j for j in others if "--chunk" in j["args"]]
    assert any(overlap(a, b) for i, a in enumerate(chunks) for b in chunks[i + 1:])
