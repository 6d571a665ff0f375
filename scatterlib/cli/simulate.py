"""``scatterlib simulate``: trace photons and write an HDF5 file of tallies."""

from __future__ import annotations

import sys

from scatterlib.config import (
    BACKENDS, ESTIMATORS, SCENES, WEIGHTINGS, apply_assignment, load_yaml, make_config,
    parse_assignment,
)
from scatterlib.errors import ScatterlibError

OPTIONS = [  # (flag, config key, help); values are validated by make_config
    ("--scene", "scene", f"scene: {', '.join(SCENES)} (default pencil)"),
    ("--g", "g", "Henyey-Greenstein anisotropy, |g| < 1 (default 0.9)"),
    ("--albedo", "albedo", "single-scattering albedo in [0, 1] (default 0.99)"),
    ("--photons", "photons", "number of source photons, e.g. 1e6 (default 1e6)"),
    ("--seed", "seed", "random seed (default 1)"),
    ("--chunk", "chunk", "independent stream index for split runs (default 0)"),
    ("--backend", "backend", f"{', '.join(BACKENDS)} (default numba)"),
    ("--estimator", "estimator", f"fluence estimator: {', '.join(ESTIMATORS)}"),
    ("--weighting", "weighting", f"{', '.join(WEIGHTINGS)} (default implicit)"),
    ("--batches", "batches", "batches behind the standard errors (default 32)"),
    ("--threads", "threads", "numba threads, 0 = all cores (result does not depend on it)"),
    ("--cutoff-radius", "cutoff_radius", "escape radius in mfp (default 500)"),
]


def register(sub) -> None:
    p = sub.add_parser("simulate", help="trace photons, write tallies to HDF5",
                       description="Trace photons through an infinite medium and write "
                                   "radiance/fluence/irradiance tallies with errors to HDF5. "
                                   "Settings: defaults < --config YAML < options < --set.")
    p.add_argument("-o", "--output", required=True, help="output HDF5 file")
    p.add_argument("--config", help="YAML file of settings (keys as in the README)")
    for flag, key, text in OPTIONS:
        p.add_argument(flag, dest=key, metavar="X", help=text)
    p.add_argument("--include-uncollided", dest="include_uncollided", action="store_const",
                   const=True, default=None, help="pencil: keep the uncollided beam in radiance")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="any setting, e.g. --set grid.n_rho=30 (repeatable)")
    p.add_argument("--quiet", action="store_true", help="no progress output")
    p.set_defaults(func=run)


def run(args) -> int:
    from scatterlib.cli import unwind_on_sigterm

    unwind_on_sigterm()
    from scatterlib.io import check_writable, write_result
    from scatterlib.simulate import run_simulation

    values = load_yaml(args.config) if args.config else {}
    for flag, key, _ in OPTIONS:
        v = getattr(args, key)
        if v is not None:
            values[key] = v
    if args.include_uncollided is not None:
        values["include_uncollided"] = True
    for item in args.set:
        apply_assignment(values, *parse_assignment(item))
    cfg = make_config(values)
    out = check_writable(args.output)
    if not args.quiet:
        print(f"simulate: {cfg.scene} scene, g = {cfg.g}, albedo = {cfg.albedo}, "
              f"{cfg.photons:.3g} photons, backend {cfg.backend}", file=sys.stderr)
    result = run_simulation(cfg, progress=not args.quiet)
    try:
        write_result(out, result)
    except OSError as exc:
        raise ScatterlibError(f"cannot write {out}: {exc.strerror or exc}") from None
    if not args.quiet:
        a = result.attrs
        print(f"simulate: wrote {out} ({a['events']:.3g} collisions in "
              f"{a['trace_seconds']:.1f} s, {a['events'] / max(a['trace_seconds'], 1e-9) / 1e6:.1f}"
              f" M/s)", file=sys.stderr)
    return 0
