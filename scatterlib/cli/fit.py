"""``scatterlib fit IN.h5 -o FITS.h5``: lobe models fitted in every (rho, z) bin."""

from __future__ import annotations

import os
import sys
import time

from scatterlib.errors import ScatterlibError

HELP = "fit spherical Gaussian and double exponential lobes to a pencil simulation's radiance"


def _csv(kind, names):
    """A comma list of the fit file layout's ``MODELS`` or ``VARIANTS`` (imported when the
    option is parsed, so that ``scatterlib --help`` stays quick)."""

    def parse(text):
        from scatterlib.lobes import fitfile

        choices = getattr(fitfile, names)
        items = tuple(s.strip() for s in text.split(",") if s.strip())
        bad = [s for s in items if s not in choices]
        if not items or bad:
            raise ScatterlibError(f"--{kind}: expected a comma list of {', '.join(choices)}, got {text!r}")
        return items

    return parse


def _pair(text):
    try:
        a, b = (int(s) for s in text.split(","))
    except ValueError:
        raise ScatterlibError(f"expected two integers 'I,J', got {text!r}") from None
    return a, b


# FitSettings field -> the option that sets it (library errors name fields, not options)
OPTION_OF_SETTING = {
    "models": "--models", "variants": "--variants", "n_sub": "--subsamples", "zero_bins": "--zero-bins",
    "residuals": "--residuals", "weights": "--weights", "min_nonzero": "--min-nonzero", "min_snr": "--min-snr",
    "mcmc": "--mcmc",
    "mcmc_stride": "--mcmc-stride", "mcmc_bins": "--mcmc-bin", "mcmc_variants": "--mcmc-variants",
    "mcmc_settings.n_tau": "--mcmc-ntau", "mcmc_settings.max_steps": "--mcmc-max-steps",
    "mcmc_settings.n_walkers": "--mcmc-walkers", "mcmc_settings.prior": "--mcmc-prior", "seed": "--seed",
    "mcmc_settings.independence": "--mcmc-independence", "mcmc_settings.de_shape_scale": "--mcmc-de-shape",
    "jobs": "--jobs",
}


def register(subparsers):
    p = subparsers.add_parser("fit", help=HELP, description=HELP + ". See docs/lobes.md.")
    p.add_argument("input", metavar="IN.h5", help="pencil simulation file (scatterlib simulate)")
    p.add_argument("-o", "--output", required=True, metavar="FITS.h5", help="output HDF5 file (written atomically)")
    p.add_argument("--figures", metavar="DIR", help="also write the figures (PNG and PDF) to DIR (replaced "
                   "as a whole, only once every figure is drawn; drawn by --jobs processes)")
    p.add_argument("--light", choices=("multiple", "total"), default="multiple",
                   help="the light fitted: multiple = radiance_multiple, scattered twice or more, the "
                        "once-scattered ridge at phi = 0 left out (default; needs the order tallies); "
                        "total = radiance, all scattered light")
    p.add_argument("--models", default="sg,de", type=_csv("models", "MODELS"), help="models to fit (default sg,de)")
    p.add_argument("--variants", default="fixed,free", type=_csv("variants", "VARIANTS"),
                   help="lobe axis from the starting estimate (fixed) and/or fitted (free); default both")
    p.add_argument("--subsamples", type=int, default=3, metavar="N",
                   help="N x N points per angular bin for the bin-averaged models (default 3)")
    p.add_argument("--zero-bins", choices=("floor", "exclude"), default="floor",
                   help="zero-count bins: sigma floor of one count (default) or excluded")
    p.add_argument("--residuals", choices=("linear", "log"), default="linear",
                   help="least-squares residual space (default linear, sigma-weighted)")
    p.add_argument("--weights", choices=("model", "data"), default="model",
                   help="least-squares weights: model-based variances, re-weighted until settled (default), "
                        "or each bin's own error (biased for sharp lobes)")
    p.add_argument("--min-nonzero", type=int, default=10, metavar="N",
                   help="fit a bin only if at least N angular bins have counts (default 10)")
    p.add_argument("--min-snr", type=float, default=5.0, help="... and its total S/N is at least this (default 5)")
    p.add_argument("--mcmc", choices=("default", "all", "none", "list"), default="default",
                   help="bins that get emcee: default = coarse sub-grid + figure bins; list = only --mcmc-bin")
    p.add_argument("--mcmc-stride", type=_pair, default=(3, 4), metavar="SR,SZ",
                   help="sub-grid of the default MCMC bins: every SR-th rho and SZ-th z bin (default 3,4)")
    p.add_argument("--mcmc-bin", type=_pair, action="append", default=[], metavar="I,J",
                   help="also run MCMC in bin (rho index I, z index J); repeatable")
    p.add_argument("--mcmc-variants", default="fixed,free", type=_csv("mcmc-variants", "VARIANTS"),
                   help="variants that get MCMC (default fixed,free)")
    p.add_argument("--mcmc-ntau", type=float, default=50.0, help="chain length in autocorrelation times (default 50)")
    p.add_argument("--mcmc-max-steps", type=int, default=5000, help="step budget per chain (default 5000)")
    p.add_argument("--mcmc-walkers", type=int, default=0, help="walkers (default 2 x parameters + 4, >= 8)")
    p.add_argument("--mcmc-independence", type=float, default=0.7, metavar="SHARE",
                   help="share of independence proposals among emcee's moves, in [0, 1) (default 0.7; "
                        "0 = differential-evolution moves only)")
    p.add_argument("--mcmc-prior", choices=("jeffreys", "flat"), default="jeffreys",
                   help="MCMC prior inside the parameter bounds: Jeffreys (default) or flat in the fitted parameters")
    p.add_argument("--mcmc-de-shape", type=float, default=3.0, metavar="SCALE",
                   help="sd of the double exponential's shape prior, a Gaussian in its bend gamma / (kappa + "
                        "1/sqrt 2) (default 3; 0 = none; docs/lobes.md)")
    p.add_argument("--seed", type=int, default=0, help="base seed of the MCMC (default 0)")
    p.add_argument("--jobs", type=int, default=os.cpu_count() or 1, help="worker processes (default: all cores)")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress on stderr")
    p.set_defaults(func=run)


def run(args) -> int:
    from scatterlib.cli import unwind_on_sigterm
    from scatterlib.lobes.pipeline import SettingsError

    unwind_on_sigterm()  # SIGTERM unwinds like Ctrl-C: the workers are stopped, nothing is written

    try:
        return _run(args)
    except SettingsError as exc:
        option = OPTION_OF_SETTING.get(exc.setting)
        if option is None:
            raise
        raise ScatterlibError(f"{option} {exc.requirement}") from None


def _run(args) -> int:
    from scatterlib.lobes import fitfile
    from scatterlib.lobes import mcmc as MC
    from scatterlib.lobes import pipeline as P

    if os.path.abspath(args.input) == os.path.abspath(args.output):
        raise ScatterlibError("the output file must differ from the input file")
    out_dir = os.path.dirname(os.path.abspath(args.output))
    if not os.path.isdir(out_dir):
        raise ScatterlibError(f"output folder does not exist: {out_dir}")
    settings = P.FitSettings(
        models=args.models, variants=args.variants, n_sub=args.subsamples, zero_bins=args.zero_bins,
        residuals=args.residuals, weights=args.weights, min_nonzero=args.min_nonzero, min_snr=args.min_snr,
        mcmc=args.mcmc,
        mcmc_stride=args.mcmc_stride, mcmc_bins=tuple(args.mcmc_bin),
        mcmc_variants=tuple(v for v in args.mcmc_variants if v in args.variants),
        mcmc_settings=MC.McmcSettings(n_walkers=args.mcmc_walkers, n_tau=args.mcmc_ntau,
                                      max_steps=args.mcmc_max_steps, prior=args.mcmc_prior,
                                      independence=args.mcmc_independence, de_shape_scale=args.mcmc_de_shape),
        seed=args.seed, jobs=args.jobs,
    )
    settings.validate()
    t0 = time.perf_counter()
    try:
        sim = P.read_simulation(args.input, args.light)
    except P.NoOrderTallies as exc:
        raise ScatterlibError(str(exc).replace("(light 'total')", "with --light total")) from None
    extra = ()
    if settings.mcmc == "default":
        from scatterlib.lobes.figures import figure_bins

        extra = figure_bins(sim.rho, sim.z).all_bins()
    maps = P.fit_all(sim, settings, extra_mcmc=extra, progress=not args.quiet)
    fitfile.write(maps, args.output)
    if not args.quiet:
        print(f"fit: wrote {args.output} ({time.perf_counter() - t0:.0f} s)", file=sys.stderr)
    if args.figures:
        from scatterlib.cli.interrupt import InterruptedAfter
        from scatterlib.io import atomic_dir
        from scatterlib.lobes.figures import make_figures

        try:
            with atomic_dir(args.figures) as tmp:  # all the figures or none
                paths = make_figures(args.input, args.output, tmp, jobs=args.jobs)
        except KeyboardInterrupt:
            raise InterruptedAfter(f"{args.output} was written, no figures") from None
        if not args.quiet:
            print(f"fit: wrote {len(paths)} figures to {args.figures}", file=sys.stderr)
    return 0
