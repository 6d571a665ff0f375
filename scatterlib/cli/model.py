"""``scatterlib model build|check|render-compare|show``: the lobe model of the whole medium
(docs/lobe-model.md)."""

from __future__ import annotations

import json
import os
import sys
import time

from scatterlib.errors import ScatterlibError

HELP = ("build, check or show the lobe model of the whole medium (lobe parameters over rho, z, g, "
        "albedo), or render beam scenes with it against the light tracer")


def register(subparsers):
    p = subparsers.add_parser("model", help=HELP, description=HELP + ". See docs/lobe-model.md.")
    sub = p.add_subparsers(dest="model_command", metavar="ACTION", parser_class=type(p))
    sub.required = True

    b = sub.add_parser("build", help="build lobe_model.h5 from the fits of a model sweep")
    b.add_argument("fits", nargs="+", metavar="FITS.h5",
                   help="fit files (scatterlib fit --variants free) of a full g x albedo grid, "
                        "all on one grid in transport mfp")
    b.add_argument("-o", "--output", required=True, metavar="MODEL.h5", help="the model file (written atomically)")
    b.add_argument("--config-file", nargs="*", default=[], metavar="YAML",
                   help="workflow config files, stored in the model as its provenance")
    b.add_argument("-q", "--quiet", action="store_true", help="no progress on stderr")
    b.set_defaults(func=run_build)

    c = sub.add_parser("check", help="cross-validate a model: held-out sweep lines and test media")
    c.add_argument("model", metavar="MODEL.h5", help="the model (scatterlib model build)")
    c.add_argument("--fits", nargs="+", required=True, metavar="FITS.h5", help="the sweep's fit files")
    c.add_argument("--sims", nargs="+", required=True, metavar="SIM.h5",
                   help="the sweep's simulations, in the order of --fits")
    c.add_argument("--test-fits", nargs="*", default=[], metavar="FITS.h5", help="fits of test media")
    c.add_argument("--test-sims", nargs="*", default=[], metavar="SIM.h5",
                   help="simulations of the test media, in the order of --test-fits")
    c.add_argument("-o", "--output", required=True, metavar="DIR", help="folder of the table and figures")
    c.add_argument("-q", "--quiet", action="store_true", help="no progress on stderr")
    c.set_defaults(func=run_check)

    r = sub.add_parser("render-compare",
                       help="render beam scenes with the lobe model, diffusion and single "
                            "scattering, against a long light-tracer render")
    r.add_argument("scenes", nargs="+", metavar="SCENE.yaml",
                   help="scene files with a beam in one homogeneous medium (their integrator is replaced)")
    r.add_argument("--model", metavar="MODEL.h5", help="lobe model file (default: the packaged one)")
    r.add_argument("--gt-time", type=float, default=240.0, help="seconds of the ground truth render (default 240)")
    r.add_argument("--lt-times", default="15,60",
                   help="two or more light-tracer render times for its error law (default 15,60)")
    r.add_argument("-o", "--output", required=True, metavar="DIR", help="folder of the table and figures")
    r.add_argument("-q", "--quiet", action="store_true", help="no progress on stderr")
    r.set_defaults(func=run_render_compare)

    s = sub.add_parser("show", help="describe a model file (default: the packaged model)")
    s.add_argument("model", nargs="?", metavar="MODEL.h5", help="model file (default: the packaged one)")
    s.set_defaults(func=run_show)


def _say(args, msg):
    if not args.quiet:
        print(msg, file=sys.stderr, flush=True)


def run_build(args) -> int:
    from scatterlib.cli import unwind_on_sigterm
    from scatterlib.lobes.lobemodel import LobeModel

    unwind_on_sigterm()  # SIGTERM unwinds like Ctrl-C: the atomic writer leaves no file
    t0 = time.perf_counter()
    config = {}
    for path in args.config_file:
        rel = os.path.relpath(path)
        try:
            with open(path) as fh:  # keyed by the path from the working folder, if below it
                config[path if rel.startswith("..") else rel] = fh.read()
        except OSError as exc:
            raise ScatterlibError(f"cannot read config file {path}: {exc.strerror}") from None
    model = LobeModel.build(args.fits, attrs={"config_files": json.dumps(config)},
                            progress=None if args.quiet else (lambda m: _say(args, m)))
    model.save(args.output)
    _say(args, f"model build: {args.output} ({os.path.getsize(args.output) / 1e6:.2f} MB) in "
               f"{time.perf_counter() - t0:.1f} s")
    return 0


def _pairs(fits, sims, what):
    if len(fits) != len(sims):
        raise ScatterlibError(f"model check: {len(fits)} {what}fit files but {len(sims)} simulations")
    return list(zip(fits, sims))


def run_check(args) -> int:
    from scatterlib.cli import unwind_on_sigterm
    from scatterlib.io import atomic_dir
    from scatterlib.lobes.lobemodel import LobeModel

    unwind_on_sigterm()
    t0 = time.perf_counter()
    model = LobeModel.load(args.model)
    # written to a hidden folder beside DIR, renamed to DIR at the end: no half-written folder
    with atomic_dir(args.output) as work:
        _check(args, model, work)
    _say(args, f"model check: {args.output} in {time.perf_counter() - t0:.1f} s")
    return 0


def _check(args, model, work):
    from scatterlib import csvfile
    from scatterlib.lobes import modelcheck as MC
    from scatterlib.lobes import modelfigures
    from scatterlib.lobes.fitfile import FitFile
    from scatterlib.lobes.lobemodel import MODELS, LobeModel
    from scatterlib.lobes.pipeline import read_simulation

    def load(pairs):
        out = []
        for f, s in pairs:
            ff = FitFile.open(f)
            out.append((ff, read_simulation(s, "multiple"), MC.read_moments(s)))
        return out

    sweep = load(_pairs(args.fits, args.sims, ""))
    tests = load(_pairs(args.test_fits, args.test_sims, "test "))
    by_fits = {id(ff): (sim, mom) for ff, sim, mom in sweep + tests}
    rows = []

    def run(kind, mdl, items):
        for ff, sim, mom in items:
            for lobe in MODELS:
                rows.append({"kind": kind, **MC.check_medium(mdl, sim, mom, ff, lobe)})
            _say(args, f"model check: {kind} g {ff.source('g'):g} albedo {ff.source('albedo'):g}: "
                       + ", ".join(f"{row['lobe']} chi2/dof {row['chi2_red_model']:.3g} (fit "
                                   f"{row['chi2_red_fit']:.3g}), fluence {row['fluence_err_model']:.1%}"
                                   for row in rows[-2:]))

    run("in_model", model, sweep)
    run("test", model, tests)
    all_fits = [ff for ff, _, _ in sweep]
    for kind, _value, keep, left in MC.held_out(all_fits):
        reduced = LobeModel.build(keep)
        run(kind, reduced, [(ff, *by_fits[id(ff)]) for ff in left])
    table = os.path.join(work, "crossval.csv")
    csvfile.write(table, MC.COLUMNS, rows,
                  comment="lobe model against simulations, medians over the usable bins of each "
                          "medium (docs/lobe-model.md, 'Cross-validation')")
    for path in modelfigures.all_figures(model, sweep, rows, work):
        _say(args, f"model check: wrote {os.path.basename(path)}")
    _say(args, f"model check: crossval.csv, {len(rows)} rows")


def run_render_compare(args) -> int:
    from scatterlib import csvfile
    from scatterlib.cli import unwind_on_sigterm
    from scatterlib.io import atomic_dir
    from scatterlib.render import model_compare as MCMP

    unwind_on_sigterm()
    try:
        lt_times = [float(x) for x in args.lt_times.split(",")]
    except ValueError:
        raise ScatterlibError(f"model render-compare: --lt-times: expected numbers, got {args.lt_times!r}") from None
    if len(lt_times) < 2 or min(lt_times) <= 0 or not args.gt_time > 0:
        raise ScatterlibError("model render-compare: --gt-time > 0 and two or more --lt-times > 0 needed")
    model = os.path.abspath(args.model) if args.model else None
    for scene in args.scenes:          # every scene parses before any long render
        MCMP.check_scene(scene, model)
    with atomic_dir(args.output) as work:
        rows = []
        for scene in args.scenes:
            rows += MCMP.compare_scene(scene, model, args.gt_time, lt_times, work,
                                       say=None if args.quiet else (lambda m: _say(args, m)))
        csvfile.write(os.path.join(work, "results.csv"), MCMP.COLUMNS, rows,
                      comment="model renders against the light tracer (green channel); "
                              "docs/render.md, 'The model integrator'")
    for r in rows:
        print(f"{r['scene']},{r['method']},error {r['rel_rms_error']:.4f},profile {r['profile_error']:.4f},"
              f"{r['seconds']:.2f} s,light tracer {r['light_tracer_seconds_to_same_error']:.3g} s")
    return 0


def run_show(args) -> int:
    from scatterlib.lobes.lobemodel import LobeModel

    model = LobeModel.load(args.model)
    print(model.describe())
    for key in ("photons", "seed", "fit_settings"):
        if key in model.attrs:
            print(f"{key}: {model.attrs[key]}")
    return 0
