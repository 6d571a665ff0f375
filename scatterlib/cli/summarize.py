"""``scatterlib summarize``: tables and figures across a whole sweep.

Reads the fit files of every pencil point (``scatterlib fit``) and the validation tables of
every point-scene group (``scatterlib validate``) and writes, into one directory:

- ``lobe_models.csv`` / ``.h5``: per fitted light (``multiple``: scattered twice or more;
  ``total``: all scattered light; the fit file's ``light``), (g, albedo), lobe-axis variant and
  region (all fitted bins,
  and bins near the source, r = sqrt(rho^2 + z^2) < 1 mfp): the number of bins where both models
  were fitted, the fraction where the double exponential (DE) has the lower reduced chi^2 than
  the spherical Gaussian (SG), and each model's median reduced chi^2;
- ``lobe_model_wins.png/pdf``: that fraction as maps over (g, albedo): where each model wins,
  the lights side by side (fit each point with ``--light total`` and ``--light multiple`` and
  give both files to compare them);
- ``lobe_model_chi2.png/pdf``: the median reduced chi^2 of both models against albedo, per g,
  one row per light;
- ``validation.csv``: all validation tables in one, and ``validation_errors.png/pdf``: each
  approximation's RMS relative error against the exact solution, near and far, against albedo;
- ``order_shares.csv``: every pencil point's fluence by scattering order integrated over the
  regions near the source, on the axis and over the grid (the validation's ``order_shares.csv``,
  gathered), and ``order_shares.png/pdf``: each order's share of the fluence against g, one
  line per albedo, per region, next to the infinite medium's all-space share a^k (1 - a), and
  the part of the all-space fluence each region holds;
- ``single_dominance.csv`` and ``single_dominance.png/pdf``: how far along the axis and across
  the beam the once-scattered light carries more fluence than all higher orders together,
  against g and albedo.

The command only gathers numbers the other commands computed; it fits nothing.
"""

from __future__ import annotations

import os
import sys

import numpy as np

from scatterlib import csvfile
from scatterlib.errors import ScatterlibError
from scatterlib.plotting import pyplot, save_figure

LOBE_COLUMNS = ("light", "g", "albedo", "variant", "region", "n_bins", "frac_de_better",
                "median_chi2_red_sg", "median_chi2_red_de", "file")
STATS_COLUMNS = ("n_bins", "frac_de_better", "median_chi2_red_sg", "median_chi2_red_de")


def register(sub) -> None:
    p = sub.add_parser(
        "summarize", help="sweep-wide tables and figures from fit files and validation tables",
        description="Gather the fits of every pencil point and the validation tables into "
                    "sweep-wide tables (CSV, HDF5) and figures (PNG, PDF): where each lobe model "
                    "wins as a function of g and albedo, and each approximation's error.")
    p.add_argument("--fits", nargs="*", default=[], metavar="FITS.h5",
                   help="fit files written by scatterlib fit")
    p.add_argument("--validation", nargs="*", default=[], metavar="DIR_OR_CSV",
                   help="validation_table.csv files or directories holding one, and/or the "
                        "order_shares.csv and single_dominance.csv of pencil validations "
                        "(directories without any are skipped)")
    p.add_argument("--out-dir", required=True, help="output directory (written atomically)")
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    p.set_defaults(func=run)


def _say(args, msg):
    if not args.quiet:
        print(f"summarize: {msg}", file=sys.stderr, flush=True)


def lobe_rows(path: str) -> list[dict]:
    """One row per (variant, region) of one fit file."""
    from scatterlib.lobes.fitfile import VARIANTS, FitFile

    ff = FitFile.open(path)
    g, albedo, light = float(ff.source("g")), float(ff.source("albedo")), ff.light
    rho, z = np.meshgrid(ff.rho, ff.z, indexing="ij")
    near = np.hypot(rho, z) < _near_radius()
    rows = []
    for variant in VARIANTS:
        if not (ff.has("sg", variant) and ff.has("de", variant)):
            continue
        sg, de = (ff.quantity(m, variant, "chi2_red") for m in ("sg", "de"))
        both = np.isfinite(sg) & np.isfinite(de)
        for region, mask in (("all", both), ("near", both & near)):
            n = int(mask.sum())
            rows.append({
                "light": light, "g": g, "albedo": albedo, "variant": variant, "region": region, "n_bins": n,
                "frac_de_better": float(np.mean(de[mask] < sg[mask])) if n else np.nan,
                "median_chi2_red_sg": float(np.median(sg[mask])) if n else np.nan,
                "median_chi2_red_de": float(np.median(de[mask])) if n else np.nan,
                "file": path,
            })
    if not rows:
        raise ScatterlibError(f"{path}: no reduced chi^2 of both models (sg and de) in any variant")
    return rows


VALIDATION_TABLE = "validation_table.csv"


def _near_radius() -> float:
    """mfp: "near the source", bins with centre r below it (the order shares' region too)."""
    from scatterlib.validate.shares import NEAR_RADIUS  # imported late: scatterlib.validate is slow

    return NEAR_RADIUS


def _tables() -> tuple[str, str, str]:
    """The table kinds summarize gathers: validation, order shares, single dominance."""
    from scatterlib.validate.shares import DOMINANCE_TABLE, SHARE_TABLE

    return VALIDATION_TABLE, SHARE_TABLE, DOMINANCE_TABLE


def read_tables(items: list[str]) -> dict[str, tuple[list[str], list[dict]]]:
    """(header, rows) of each table kind (:func:`_tables`), gathered from every item: a
    directory (each kind it holds) or a file named after its kind (any other name counts as a
    validation table). Directories holding none are skipped."""
    tables = _tables()
    found: dict[str, tuple[list[str] | None, list[dict]]] = {name: (None, []) for name in tables}
    for item in items:
        if os.path.isdir(item):
            paths = [(name, os.path.join(item, name)) for name in tables]
            paths = [(name, p) for name, p in paths if os.path.isfile(p)]
        else:
            if not os.path.isfile(item):
                raise ScatterlibError(f"no validation table at {item}")
            base = os.path.basename(item)
            paths = [(base if base in tables else VALIDATION_TABLE, item)]
        for name, path in paths:
            header, rows = found[name]
            header, more = csvfile.read(path, header)
            found[name] = (header, rows + more)
    return {name: (header or [], rows) for name, (header, rows) in found.items()}


def read_validation(items: list[str]) -> tuple[list[str], list[dict]]:
    """Rows of every validation_table.csv given (files, or directories holding one)."""
    return read_tables(items)[VALIDATION_TABLE]


def _lobe_dataset(rows):
    """The lobe table as an xarray Dataset over (light, variant, region, g, albedo).

    Raises:
        ScatterlibError: two fit files of the same light and point.
    """
    import xarray as xr

    from scatterlib.lobes.fitfile import LIGHTS, VARIANTS

    seen = {}
    for r in rows:
        key = (r["light"], r["g"], r["albedo"], r["variant"], r["region"])
        if key in seen:
            raise ScatterlibError(f"two fits of light {r['light']} at g = {r['g']:g}, albedo = "
                                  f"{r['albedo']:g}: {seen[key]} and {r['file']}")
        seen[key] = r["file"]
    lights = [x for x in LIGHTS if any(r["light"] == x for r in rows)]

    gs = sorted({r["g"] for r in rows})
    als = sorted({r["albedo"] for r in rows})
    variants = [v for v in VARIANTS if any(r["variant"] == v for r in rows)]
    regions = ["all", "near"]
    shape = (len(lights), len(variants), len(regions), len(gs), len(als))
    data = {k: np.full(shape, np.nan) for k in STATS_COLUMNS}
    for r in rows:
        idx = (lights.index(r["light"]), variants.index(r["variant"]), regions.index(r["region"]),
               gs.index(r["g"]), als.index(r["albedo"]))
        for k in data:
            data[k][idx] = r[k]
    dims = ("light", "variant", "region", "g", "albedo")
    long = {"n_bins": "bins where both models were fitted",
            "frac_de_better": "fraction of bins where DE has the lower reduced chi^2",
            "median_chi2_red_sg": "median reduced chi^2 of the spherical Gaussian",
            "median_chi2_red_de": "median reduced chi^2 of the double exponential"}
    ds = xr.Dataset(
        {k: (dims, v, {"long_name": long[k], "units": "1"}) for k, v in data.items()},
        coords={"light": lights, "variant": variants, "region": regions, "g": gs, "albedo": als},
        attrs={"title": "scatterlib sweep summary: lobe models",
               "near_radius_mfp": _near_radius(),
               "region_near": f"bins with sqrt(rho^2 + z^2) < {_near_radius()} mfp"},
    )
    return ds


LIGHT_TITLES = {"multiple": "multiply scattered light", "total": "all scattered light"}


def fig_wins(ds, out):
    plt = pyplot()

    lights, regions = list(ds["light"].values), list(ds["region"].values)
    nv, nc = ds.sizes["variant"], len(lights) * len(regions)
    fig, axes = plt.subplots(nv, nc, figsize=(4.2 * nc, 3.4 * nv), squeeze=False,
                             constrained_layout=True)
    for i, v in enumerate(ds["variant"].values):
        for j, (light, reg) in enumerate((a, b) for b in regions for a in lights):
            ax = axes[i, j]
            sel = ds.sel(light=light, variant=v, region=reg)
            f, n = sel["frac_de_better"].values, sel["n_bins"].values
            im = ax.imshow(f, origin="lower", cmap="RdBu_r", vmin=0, vmax=1, aspect="auto")
            for a in range(f.shape[0]):
                for b in range(f.shape[1]):
                    txt = "–" if not np.isfinite(f[a, b]) else f"{f[a, b]:.2f}\n({int(n[a, b])})"
                    ax.text(b, a, txt, ha="center", va="center", fontsize=7)
            ax.set_xticks(range(ds.sizes["albedo"]), [f"{x:g}" for x in ds["albedo"].values])
            ax.set_yticks(range(ds.sizes["g"]), [f"{x:g}" for x in ds["g"].values])
            ax.set_xlabel("albedo")
            ax.set_ylabel("g")
            where = "all fitted bins" if reg == "all" else rf"$r$ < {_near_radius():g} mfp"
            ax.set_title(f"{LIGHT_TITLES.get(light, light)}\nlobe axis {v}; {where}", fontsize=9)
    fig.colorbar(im, ax=axes, shrink=0.8,
                 label=r"fraction of bins where DE has lower $\chi^2_\nu$ than SG")
    fig.suptitle("Where each lobe model wins (red: double exponential, blue: spherical Gaussian);"
                 " numbers: fraction (bins)", fontsize=10)
    save_figure(fig, os.path.join(out, "lobe_model_wins"))


def fig_chi2(ds, out):
    plt = pyplot()

    variants, lights = list(ds["variant"].values), list(ds["light"].values)
    fig, axes = plt.subplots(len(lights), len(variants), figsize=(5 * len(variants), 3.8 * len(lights)),
                             squeeze=False, constrained_layout=True)
    colors = plt.cm.viridis(np.linspace(0, 0.85, ds.sizes["g"]))
    for row, light in zip(axes, lights):
        for ax, v in zip(row, variants):
            for c, g in zip(colors, ds["g"].values):
                sel = ds.sel(light=light, variant=v, region="all", g=g)
                ax.plot(ds["albedo"], sel["median_chi2_red_sg"], "o--", color=c, label=f"SG, g = {g:g}")
                ax.plot(ds["albedo"], sel["median_chi2_red_de"], "s-", color=c, label=f"DE, g = {g:g}")
            ax.set_yscale("log")
            ax.axhline(1, color="grey", lw=0.8)
            ax.set_xlabel("albedo")
            ax.set_ylabel(r"median reduced $\chi^2$ over fitted bins")
            ax.set_title(f"{LIGHT_TITLES.get(light, light)}, lobe axis {v}")
            ax.grid(alpha=0.3, which="both")
            ax.legend(fontsize=7, ncol=2)
    fig.suptitle("Goodness of fit of both lobe models across the sweep (1 = as good as the noise)")
    save_figure(fig, os.path.join(out, "lobe_model_chi2"))


def fig_validation(rows, out):
    plt = pyplot()

    models = sorted({r["model"] for r in rows if r.get("model") and r["model"] != "simulation"})
    keys = [k for k in ("rms_rel_err_near", "rms_rel_err_far") if k in rows[0]]
    if not models or not keys:
        return False
    gs = sorted({float(r["g"]) for r in rows})
    styles = ["o-", "s--", "^-.", "v:", "d-"]
    fig, axes = plt.subplots(1, len(keys), figsize=(5.2 * len(keys), 3.8), squeeze=False,
                             constrained_layout=True)
    colors = plt.cm.viridis(np.linspace(0, 0.85, len(gs)))
    for ax, key in zip(axes[0], keys):
        for mi, m in enumerate(models):
            for c, g in zip(colors, gs):
                pts = sorted((float(r["albedo"]), float(r[key])) for r in rows
                             if r["model"] == m and float(r["g"]) == g and r[key] not in ("", "nan"))
                if pts:
                    x, y = zip(*pts)
                    ax.plot(x, y, styles[mi % len(styles)], color=c, ms=4,
                            label=f"{m}, g = {g:g}")
        ax.set_yscale("log")
        ax.set_xlabel("albedo")
        region = "near the source (r < 1 mfp)" if key.endswith("near") else "far (r > 2 mfp)"
        ax.set_ylabel("RMS relative error against exact")
        ax.set_title(region)
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=6, ncol=2)
    fig.suptitle("Point source: error of each approximation against the exact transport solution")
    save_figure(fig, os.path.join(out, "validation_errors"))
    return True


def _check_points(rows, what):
    """Stop when a pencil point comes twice (rows: one per point and table)."""
    seen = {}
    for r in rows:
        key = (float(r["g"]), float(r["albedo"]))
        if key in seen:
            raise ScatterlibError(f"two {what} of g = {key[0]:g}, albedo = {key[1]:g}: "
                                  f"{seen[key]} and {r['file']}")
        seen[key] = r["file"]


def _by_albedo(rows):
    """Albedos (ascending) and one colour each."""
    plt = pyplot()
    albedos = sorted({float(r["albedo"]) for r in rows})
    return albedos, plt.cm.viridis(np.linspace(0, 0.85, len(albedos)))


def fig_order_shares(rows, out):
    """Each order's share of the fluence against g, one line per albedo, one column per
    region; dashed: the infinite medium's all-space share; last row: the part of the all-space
    fluence 1/(1 - a) that each region holds."""
    from scatterlib.validate.shares import REGION_TITLES, REGIONS

    plt = pyplot()
    orders = sorted({(int(r["order"]), int(r["or_more"])) for r in rows})
    label = {(int(r["order"]), int(r["or_more"])): r["label"] for r in rows}
    regions = [x for x in REGIONS if any(r["region"] == x for r in rows)]
    albedos, colors = _by_albedo(rows)
    fig, axes = plt.subplots(len(orders) + 1, len(regions), figsize=(4.3 * len(regions), 2.5 * (len(orders) + 1)),
                             squeeze=False, sharex=True, constrained_layout=True)
    for j, region in enumerate(regions):
        for i, (k, more) in enumerate(orders):
            ax = axes[i, j]
            for a, c in zip(albedos, colors):
                pts = sorted((float(r["g"]), float(r["share"]), float(r["share_err"]), float(r["all_space_share"]))
                             for r in rows if r["region"] == region and float(r["albedo"]) == a
                             and (int(r["order"]), int(r["or_more"])) == (k, more))
                if not pts:
                    continue
                g, sh, err, exact = map(np.asarray, zip(*pts))
                ax.errorbar(g, sh, yerr=err, fmt="o-", color=c, ms=4, capsize=2, label=f"albedo {a:g}")
                ax.axhline(exact[0], color=c, ls="--", lw=0.9)
            ax.set_ylim(bottom=0)
            ax.grid(alpha=0.3)
            if j == 0:
                ax.set_ylabel(f"share: {label[(k, more)]}", fontsize=9)
            if i == 0:
                ax.set_title(REGION_TITLES[region], fontsize=10)
        ax = axes[-1, j]
        for a, c in zip(albedos, colors):
            pts = sorted({(float(r["g"]), float(r["region_integral"]) * (1.0 - a)) for r in rows
                          if r["region"] == region and float(r["albedo"]) == a})
            if pts:
                ax.plot(*zip(*pts), "s-", color=c, ms=4)
        ax.set_ylim(0, 1.05)
        ax.grid(alpha=0.3)
        ax.set_xlabel("Henyey-Greenstein g")
        if j == 0:
            ax.set_ylabel("region's part of the\nall-space fluence 1/(1-a)", fontsize=9)
    axes[0, 0].legend(fontsize=7)
    fig.suptitle("Share of the pencil beam's fluence by scattering order (region integrals of the "
                 "bin averages; error bars: upper bounds of 1σ)\ndashed: infinite medium, all "
                 "space, $a^k(1-a)$ ($k$ or more: $a^k$); the grid holds the part of the light "
                 "shown in the last row", fontsize=10)
    save_figure(fig, os.path.join(out, "order_shares"))


def fig_single_dominance(rows, out):
    """How far the once-scattered light dominates, against g, one line per albedo: along the
    axis and across the beam; bounds where it dominates throughout the grid or nowhere."""
    plt = pyplot()
    directions = [d for d in ("axis", "radial") if any(r["direction"] == d for r in rows)]
    albedos, colors = _by_albedo(rows)
    marker = {"crossed": "o", "single_throughout": "^", "multiple_throughout": "v"}
    fig, axes = plt.subplots(1, len(directions), figsize=(5.2 * len(directions), 4.0), squeeze=False,
                             constrained_layout=True)
    for ax, d in zip(axes[0], directions):
        along = sorted({r["along"] for r in rows if r["direction"] == d})
        for a, c in zip(albedos, colors):
            pts = sorted((float(r["g"]), float(r["distance"]), r["status"], int(r["resolved"]))
                         for r in rows if r["direction"] == d and float(r["albedo"]) == a
                         and r["distance"] not in ("", "nan"))
            if not pts:
                continue
            ax.plot([p[0] for p in pts], [p[1] for p in pts], "-", color=c, lw=1, label=f"albedo {a:g}")
            for g, dist, status, resolved in pts:
                ax.plot([g], [dist], marker.get(status, "x"), color=c, ms=6,
                        mfc=c if resolved else "none")
        for status, m in marker.items():
            ax.plot([], [], m, color="grey", label=status.replace("_", " "))
        for edge in sorted({float(r["last_centre"]) for r in rows if r["direction"] == d}):
            ax.axhline(edge, color="grey", ls=":", lw=1)  # the grid's end: the bounds sit there
        ax.plot([], [], ":", color="grey", label="last bin centre (grid's end)")
        ax.set_ylim(bottom=0)
        ax.grid(alpha=0.3)
        ax.set_xlabel("Henyey-Greenstein g")
        ax.set_ylabel(f"{'depth z' if d == 'axis' else 'distance ρ'} where single = multiple [mfp]")
        ax.set_title(f"{'along the beam' if d == 'axis' else 'across the beam'} ({', '.join(along)})",
                     fontsize=10)
        ax.legend(fontsize=7)
    fig.suptitle("Extent of the region where once-scattered light carries more fluence than all "
                 "higher orders together\n(▲: throughout the grid, a lower bound; ▼: nowhere, an "
                 "upper bound; open: ratio not known to 30 %)", fontsize=10)
    save_figure(fig, os.path.join(out, "single_dominance"))


def run(args) -> int:
    pyplot()  # headless backend before any figure
    if not args.fits and not args.validation:
        raise ScatterlibError("nothing to summarise: give --fits and/or --validation")
    lobe = [row for path in args.fits for row in lobe_rows(path)]
    tables = read_tables(args.validation)
    header, val = tables[VALIDATION_TABLE]
    from scatterlib.io import atomic_dir
    from scatterlib.validate import shares as order_tables

    share_header, share_rows = tables[order_tables.SHARE_TABLE]
    dominance_header, dominance_rows = tables[order_tables.DOMINANCE_TABLE]
    _check_points([r for r in share_rows if r["region"] == "grid" and r["order"] == "0"], "order-share tables")

    with atomic_dir(args.out_dir) as tmp:
        if lobe:
            lobe.sort(key=lambda r: (r["light"], r["g"], r["albedo"], r["variant"], r["region"]))
            csvfile.write(os.path.join(tmp, "lobe_models.csv"), LOBE_COLUMNS, lobe,
                         comment="Per fitted light and pencil point: bins where both lobe models were fitted, "
                                 "fraction where DE has the lower reduced chi^2 than SG, median "
                                 f"reduced chi^2 of each; region near: sqrt(rho^2+z^2) < {_near_radius():g} mfp.")
            ds = _lobe_dataset(lobe)
            ds.to_netcdf(os.path.join(tmp, "lobe_models.h5"), engine="h5netcdf")
            fig_wins(ds, tmp)
            fig_chi2(ds, tmp)
            _say(args, f"lobe models: {len(args.fits)} fit files")
        if val:
            csvfile.write(os.path.join(tmp, "validation.csv"), header, val,
                         comment="All validation tables of the sweep (scatterlib validate), one row "
                                 "per (g, albedo, model).")
            fig_validation(val, tmp)
            _say(args, f"validation: {len(val)} rows")
        if share_rows:
            key = lambda r: (float(r["g"]), float(r["albedo"]))  # noqa: E731
            share_rows.sort(key=key)  # stable: region and order stay in the validation's order
            csvfile.write(os.path.join(tmp, order_tables.SHARE_TABLE), share_header, share_rows,
                         comment=order_tables.SHARE_DESCRIPTION)
            fig_order_shares(share_rows, tmp)
            n = len({key(r) for r in share_rows})
            _say(args, f"order shares: {n} pencil points")
        if dominance_rows:
            dominance_rows.sort(key=lambda r: (float(r["g"]), float(r["albedo"])))
            csvfile.write(os.path.join(tmp, order_tables.DOMINANCE_TABLE), dominance_header,
                         dominance_rows, comment=order_tables.DOMINANCE_DESCRIPTION)
            fig_single_dominance(dominance_rows, tmp)
    _say(args, f"wrote {args.out_dir}")
    return 0
