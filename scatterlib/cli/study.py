"""``scatterlib study``: error against time, extreme cases, lobe-parameter uncertainty."""

from __future__ import annotations

import sys
from pathlib import Path

from scatterlib.errors import ScatterlibError


def register(sub) -> None:
    p = sub.add_parser("study", help="error-vs-time and extreme-case studies over many files",
                       description="Summaries across many simulation or fit files: error against trace time, extreme cases, lobe-parameter uncertainty against photons.")
    s = p.add_subparsers(dest="study", metavar="STUDY", required=True)
    c = s.add_parser("convergence", help="error against trace time, figure-of-merit table",
                     description="RMS relative error against exact results (point: shell "
                                 "fluence; pencil: absorption moments) against trace time, "
                                 "per backend, estimator and weighting, each run repeated with "
                                 "independent random streams (the files' chunk). Writes "
                                 "convergence.png/.pdf (error against time, FOM per method), "
                                 "figure_of_merit.csv (every method at the largest photon count "
                                 "all methods of a scene share: FOM median and range over the "
                                 "repeats, rank, whether the rank is resolved), law.csv (methods "
                                 "traced at several photon counts: time and error per count, "
                                 "local exponents) and convergence_runs.csv (every file).")
    c.add_argument("inputs", nargs="+", help="simulation HDF5 files of the study")
    c.add_argument("--out-dir", required=True, help="folder for figure and tables")
    c.set_defaults(func=run_convergence)
    e = s.add_parser("extremes", help="table and figure of the extreme-case suite",
                     description="Finite outputs, moments against exact values, escape and "
                                 "cut-off bias, and lobe-fit flags of extreme (g, albedo).")
    e.add_argument("inputs", nargs="+", help="simulation HDF5 files")
    e.add_argument("--fits", nargs="*", default=[],
                   help="fit files; matched to a simulation by the fit's source_file attribute")
    e.add_argument("--out-dir", required=True, help="folder for figure and tables")
    e.set_defaults(func=run_extremes)
    lo = s.add_parser("lobe-errors", help="lobe-parameter uncertainty against photons",
                      description="Least-squares (and emcee) uncertainty of the lobe "
                                  "parameters in chosen bins against photon count, from fit "
                                  "files of one (g, albedo) at several photon counts.")
    lo.add_argument("inputs", nargs="+", help="fit files (scatterlib fit)")
    lo.add_argument("--bin", action="append", default=[], metavar="I,J",
                    help="bin (rho index, z index); repeatable (default 0,15 and 10,30)")
    lo.add_argument("--variant", default="fixed", choices=["fixed", "free"])
    lo.add_argument("--out-dir", required=True, help="folder for figure and table")
    lo.set_defaults(func=run_lobe_errors)
    rc = s.add_parser("render-convergence", help="renderer: RMS pixel error against time",
                      description="RMS pixel error of time-limited renders (scatterlib render "
                                  "--time) against a long reference render of the same scene "
                                  "with another seed, against render time, with the t^-1/2 "
                                  "line: table and figure.")
    rc.add_argument("reference", help="the long reference render (HDF5)")
    rc.add_argument("runs", nargs="+", help="time-limited renders of the same scene (HDF5)")
    rc.add_argument("--out-dir", required=True, help="folder for figure and table")
    rc.set_defaults(func=run_render_convergence)


def _out_dir(path: str) -> Path:
    d = Path(path)
    try:
        d.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ScatterlibError(f"cannot create {d}: {exc.strerror}") from None
    return d


def run_convergence(args) -> int:
    from scatterlib.io import read_result
    from scatterlib.studies import convergence as cv

    points = []
    for i, path in enumerate(args.inputs, 1):
        print(f"study convergence: {i}/{len(args.inputs)} {path}", file=sys.stderr)
        try:
            points.append(cv.study_point(path, read_result(path)))
        except ValueError as exc:
            raise ScatterlibError(f"{path}: {exc}") from None
    try:
        rows = cv.method_table(points)
    except ValueError as exc:
        raise ScatterlibError(str(exc)) from None
    law = cv.law_table(points)
    out = _out_dir(args.out_dir)
    cv.write_csv(out / "convergence_runs.csv", cv.points_as_rows(points))
    cv.write_csv(out / "figure_of_merit.csv", rows)
    cv.write_csv(out / "law.csv", law, cv.LAW_COLUMNS)
    cv.plot(points, str(out / "convergence"))
    print(f"{'scene':7s} {'backend':7s} {'estimator':13s} {'weighting':9s} {'N':>9s} "
          f"{'FOM [1/s]':>10s} {'min':>10s} {'max':>10s} {'ratio':>6s} resolved")
    for r in rows:
        print(f"{r['scene']:7s} {r['backend']:7s} {r['estimator']:13s} {r['weighting']:9s} "
              f"{r['photons']:9d} {r['fom_median']:10.4g} {r['fom_min']:10.4g} "
              f"{r['fom_max']:10.4g} {r['fom_ratio_to_best']:6.2f} {r['resolved_vs_next']}")
    for (scene, m), ex in cv.law_exponents(points).items():
        print(f"law {scene} {', '.join(m)}: d ln t / d ln N = {ex['time'][0]:.3f} "
              f"[{ex['time'][1]:.3f}, {ex['time'][2]:.3f}], d ln err / d ln t = "
              f"{ex['error'][0]:.3f} [{ex['error'][1]:.3f}, {ex['error'][2]:.3f}]")
    return 0


def run_extremes(args) -> int:
    import csv

    import h5py

    from scatterlib.io import read_result
    from scatterlib.studies import extremes as ex

    out = _out_dir(args.out_dir)
    fit_of = {}
    for fp in args.fits:
        with h5py.File(fp, "r") as f:
            src = f.attrs.get("source_file", "")
        fit_of[str(Path(str(src)).resolve())] = fp
    rows = []
    for i, path in enumerate(args.inputs, 1):
        print(f"study extremes: {i}/{len(args.inputs)} {path}", file=sys.stderr)
        rows.append(ex.study_row(path, read_result(path), fit_of.get(str(Path(path).resolve()))))
    keys = sorted({k for r in rows for k in r}, key=lambda k: (k not in rows[0], k))
    keys = [k for k in rows[0]] + [k for k in keys if k not in rows[0]]
    with open(out / "extremes.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=keys)
        w.writeheader()
        for r in rows:
            w.writerow(r)
    ex.plot(rows, str(out / "extremes"))
    bad = [r for r in rows if not r["all_finite"] or r.get("fit_nonfinite_values", 0)]
    worst = max((r["max_abs_moment_z"] for r in rows if r["moments_checked"]), default=0.0)
    print(f"study extremes: {len(rows)} runs, {len(bad)} with non-finite values, "
          f"largest moment |z| = {worst:.2f}")
    return 1 if bad else 0


def run_lobe_errors(args) -> int:
    from scatterlib.studies import convergence as cv
    from scatterlib.studies import lobe_errors as le

    out = _out_dir(args.out_dir)
    bins = []
    for text in args.bin or ["0,15", "10,30"]:
        try:
            i, j = (int(v) for v in text.split(","))
        except ValueError:
            raise ScatterlibError(f"--bin expects I,J (two integers), got {text!r}") from None
        bins.append((i, j))
    try:
        rows = le.collect(args.inputs, bins, args.variant)
    except (OSError, KeyError, IndexError) as exc:
        raise ScatterlibError(f"cannot read the fit files: {exc}") from None
    if not rows:
        raise ScatterlibError("no lobe parameters found in the fit files")
    cv.write_csv(out / "lobe_errors.csv", rows)
    le.plot(rows, str(out / "lobe_errors"))
    print(f"study lobe-errors: {len(args.inputs)} files, bins {bins} -> {out}", file=sys.stderr)
    return 0


def run_render_convergence(args) -> int:
    from scatterlib.studies import render_convergence as rc

    out = _out_dir(args.out_dir)
    rows = rc.study_rows(args.reference, args.runs)
    rc.write_csv(out / "render_convergence.csv", rows)
    from scatterlib.render import read_h5

    scene_file = read_h5(args.reference).attrs.get("scene_file", "scene")
    rc.plot(rows, f"{Path(str(scene_file)).name}: RMS pixel error against render time",
            str(out / "render_convergence"))
    for r in rows:
        print(f"study render-convergence: {r['seconds']:7.2f} s  {r['spp']:6d} spp  "
              f"RMS error {r['rms_error']:.4g} (predicted {r['rms_predicted']:.4g})")
    print(f"study render-convergence: slope {rc.slope(rows):.3f} (expected -0.5) -> {out}",
          file=sys.stderr)
    return 0
