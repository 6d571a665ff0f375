"""``scatterlib validate``: simulations against diffusion, Grosjean, d'Eon and exact transport."""

from __future__ import annotations

import sys
from collections import defaultdict
from pathlib import Path

from scatterlib.errors import ScatterlibError


def register(sub) -> None:
    p = sub.add_parser(
        "validate", help="compare simulation files with the theory curves (figures + table)",
        description="Point-scene files: 4 pi r^2 phi(r) per g with every albedo present against "
                    "classical diffusion, Grosjean (moment and d'Eon D) and the exact transport "
                    "solution, plus chi^2 of the simulation against exact. Pencil files: vector "
                    "irradiance arrows and a fluence-ratio map against the diffusion "
                    "approximation; with order tallies, maps of each scattering order's share of the "
                    "fluence, and order_shares.csv (each order's fluence integrated over regions "
                    "near the source, on the axis and over the grid, its share, and the "
                    "infinite medium's all-space share a^k (1 - a)) and single_dominance.csv "
                    "(where once-scattered light stops carrying more than all higher orders). "
                    "Writes PNG+PDF figures and validation_table.csv/.h5.")
    p.add_argument("files", nargs="+", metavar="SIM.h5", help="simulation files (point and/or pencil)")
    p.add_argument("--out-dir", required=True, help="directory for figures and tables (created)")
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    p.set_defaults(func=run)


def _say(args, msg):
    if not args.quiet:
        print(f"validate: {msg}", file=sys.stderr, flush=True)


def _fmt(x: float) -> str:
    return f"{x:g}"


def run(args) -> int:
    from scatterlib.io import read_result
    from scatterlib.theory import G_MAX, ExactSolutionError
    from scatterlib.validate import (
        compare_point,
        plot_pencil_fluence_ratio,
        plot_pencil_irradiance,
        plot_pencil_order_shares,
        plot_point_group,
        region_share_rows,
        single_dominance_rows,
        write_table,
    )
    from scatterlib import csvfile
    from scatterlib.validate import shares

    results = []
    for path in args.files:
        res = read_result(path)  # one-line ScatterlibError: missing / not HDF5 / not scatterlib
        scene = res.attrs.get("scene")
        needed = {"point": ("fluence",), "pencil": ("fluence", "irradiance_rho", "irradiance_z")}
        if scene not in needed:
            raise ScatterlibError(f"{path}: unknown scene {scene!r} (expected point or pencil)")
        missing = [n for n in needed[scene] if n not in res.tallies]
        if missing:
            raise ScatterlibError(f"{path}: {scene} file lacks data set {missing[0]!r}")
        results.append((path, res))
    out = Path(args.out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ScatterlibError(f"cannot create output directory {out}: {exc.strerror}") from None

    written: list[str] = []
    rows: list[dict] = []
    share_rows: list[dict] = []
    dominance_rows: list[dict] = []
    groups = defaultdict(list)
    for path, res in results:
        if res.attrs["scene"] == "point":
            g = float(res.attrs["g"])
            if abs(g) > G_MAX:
                raise ScatterlibError(f"{path}: g = {g} is outside the exact solution's range |g| <= {G_MAX}")
            _say(args, f"{path}: point scene, g = {g:g}, albedo = {res.attrs['albedo']:g}: "
                       "computing theory curves")
            try:
                comp = compare_point(res, path)
            except ExactSolutionError as exc:
                raise ScatterlibError(f"{path}: {exc}") from None
            rows.extend(comp.rows())
            groups[g].append(comp)
    for g, comps in sorted(groups.items()):
        _say(args, f"figure: point fluence, g = {g:g} ({len(comps)} albedos)")
        written += plot_point_group(comps, out / f"point_fluence_g{_fmt(g)}")
    for path, res in results:
        if res.attrs["scene"] == "pencil":
            g, a = float(res.attrs["g"]), float(res.attrs["albedo"])
            if not 0.0 <= a < 1.0:
                raise ScatterlibError(f"{path}: diffusion needs albedo < 1 (got {a})")
            _say(args, f"figure: pencil irradiance and fluence ratio, g = {g:g}, albedo = {a:g}")
            written += plot_pencil_irradiance(res, out / f"pencil_irradiance_g{_fmt(g)}_a{_fmt(a)}")
            written += plot_pencil_fluence_ratio(res, out / f"pencil_fluence_ratio_g{_fmt(g)}_a{_fmt(a)}")
            if "fluence_single" in res.tallies:  # the order tallies (setting orders)
                written += plot_pencil_order_shares(res, out / f"pencil_order_shares_g{_fmt(g)}_a{_fmt(a)}")
                share_rows += region_share_rows(res, path)
                dominance_rows += single_dominance_rows(res, path)
    if share_rows:
        for name, columns, table, text in (
                (shares.SHARE_TABLE, shares.SHARE_COLUMNS, share_rows, shares.SHARE_DESCRIPTION),
                (shares.DOMINANCE_TABLE, shares.DOMINANCE_COLUMNS, dominance_rows,
                 shares.DOMINANCE_DESCRIPTION)):
            csvfile.write(out / name, columns, table, text)
            written.append(str(out / name))
        for r in share_rows:
            if r["region"] == "near" and r["order"] == 1:
                _say(args, f"g = {r['g']:g}, albedo = {r['albedo']:g}: once-scattered share of the "
                           f"fluence within r < {shares.NEAR_RADIUS:g} mfp = {r['share']:.3f} "
                           f"(+- {r['share_err']:.2g})")
    if rows:
        csv_path, h5_path = out / "validation_table.csv", out / "validation_table.h5"
        write_table(rows, csv_path, h5_path)
        written += [str(csv_path), str(h5_path)]
        for r in rows:
            if r["model"] == "simulation":
                _say(args, f"g = {r['g']:g}, albedo = {r['albedo']:g}: simulation chi2/dof = "
                           f"{r['chi2_per_dof']:.3f} (dof {r['dof']}, p = {r['p_value']:.3g})")
    for p in written:
        _say(args, f"wrote {p}")
    return 0
