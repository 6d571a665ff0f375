"""Extreme-case study: stability of the tracer and the fits at the edges.

For each simulation file of the extreme grid (g near +-1, albedo 0 ... 1) one row: whether
every tally is finite, the escaped weight and the diffusion estimate of the cut-off bias,
the largest |z-score| of the absorption moments against their exact values (where defined:
albedo < 1 and nothing escaped), the source-adjacent and on-axis bins, and, when a fit file of
the same point is given, how many bins each lobe fit fitted cleanly or flagged, and how many
values a fitted bin lacks (which must be none).
"""

from __future__ import annotations

import numpy as np

from scatterlib.plotting import pyplot, save_figure

from scatterlib.moments import exact_moments

MOMENTS = ("mean_z", "mean_z2", "mean_rho2", "mean_r2")


def moment_zscores(attrs) -> dict[str, float] | None:
    exact = exact_moments(attrs["scene"], attrs["albedo"], attrs["g"])
    if exact is None or attrs["escaped"] > 0:
        return None
    out = {}
    for m in MOMENTS:
        err = attrs[f"{m}_err"]
        dev = attrs[m] - exact[m]
        out[m] = float(dev / err) if err > 0 else (0.0 if abs(dev) < 1e-12 else float("inf"))
    return out


def source_bins(result) -> dict[str, float]:
    """Fluence in the bin next to the source, and on the beam axis (pencil) at z = 1."""
    fl = result.tallies["fluence"]
    if result.attrs["scene"] == "point":
        return {"fluence_source_bin": float(fl.values[0]),
                "fluence_source_bin_err": float(fl.errors[0])}
    z = result.axes["z"]
    i0 = int(np.clip(np.searchsorted(z.edges, 0.0, side="right") - 1, 0, z.size - 1))
    i1 = int(np.clip(np.searchsorted(z.edges, 1.0, side="right") - 1, 0, z.size - 1))
    return {"fluence_source_bin": float(fl.values[0, i0]),
            "fluence_source_bin_err": float(fl.errors[0, i0]),
            "fluence_axis_z1": float(fl.values[0, i1]),
            "fluence_axis_z1_err": float(fl.errors[0, i1])}


def fit_summary(fit_path: str) -> dict[str, object]:
    """Missing values (must be 0) and clean/flagged bin counts per model of a fit file.

    ``fit_nonfinite_values`` counts what :func:`scatterlib.lobes.fitfile.missing_values` finds:
    fitted bins without a value (the fill value) in a least-squares or selected MCMC variable,
    NaN or inf stored in the file, non-finite attributes.
    """
    from scatterlib.lobes.fitfile import FitFile, fit_key, missing_values

    ff = FitFile.open(fit_path)
    out: dict[str, object] = {"fit_nonfinite_values": sum(missing_values(ff).values())}
    for model, variant in sorted(ff.fits(), key=lambda fit: fit_key(*fit)):  # columns by name
        status = ff.quantity(model, variant, "status")
        out[f"{fit_key(model, variant)}_clean"] = int(np.count_nonzero(status == 0))
        out[f"{fit_key(model, variant)}_flagged"] = int(np.count_nonzero(status != 0))
    return out


def study_row(path: str, result, fit_path: str | None = None) -> dict[str, object]:
    a = result.attrs
    finite = all(np.all(np.isfinite(t.values)) and np.all(np.isfinite(t.errors))
                 for t in result.tallies.values())
    row: dict[str, object] = {
        "file": str(path), "scene": a["scene"], "g": float(a["g"]), "albedo": float(a["albedo"]),
        "backend": a["backend"], "photons": int(a["photons"]), "seconds": float(a["trace_seconds"]),
        "collisions_per_photon": a["events"] / a["photons"], "all_finite": bool(finite),
        "absorbed": float(a["absorbed"]), "escaped": float(a["escaped"]),
        "cutoff_radius": float(a["cutoff_radius"]),
        "cutoff_fluence_bias_1mfp": float(a.get("cutoff_fluence_bias", float("nan"))),
    }
    row.update(source_bins(result))
    z = moment_zscores(a)
    row["max_abs_moment_z"] = max(abs(v) for v in z.values()) if z else float("nan")
    row["moments_checked"] = z is not None
    if fit_path:
        row.update(fit_summary(fit_path))
    return row


def plot(rows: list[dict], path_stem: str) -> list[str]:
    """Heat maps of max |moment z| over (g, albedo), one per scene and backend."""
    plt = pyplot()

    groups = sorted({(r["scene"], r["backend"]) for r in rows})
    ncol = min(2, len(groups))
    nrow = -(-len(groups) // ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(6.4 * ncol, 4.6 * nrow), squeeze=False)
    for ax in axes.ravel()[len(groups):]:
        ax.set_visible(False)
    for ax, (scene, backend) in zip(axes.ravel(), groups):
        rs = [r for r in rows if r["scene"] == scene and r["backend"] == backend]
        gs = sorted({r["g"] for r in rs})
        als = sorted({r["albedo"] for r in rs})
        grid = np.full((len(gs), len(als)), np.nan)
        for r in rs:
            grid[gs.index(r["g"]), als.index(r["albedo"])] = r["max_abs_moment_z"]
        im = ax.imshow(grid, cmap="RdYlGn_r", vmin=0, vmax=5, origin="lower", aspect="auto")
        for r in rs:
            i, j = gs.index(r["g"]), als.index(r["albedo"])
            if r["moments_checked"]:
                text = f"{r['max_abs_moment_z']:.1f}"
            else:
                text = f"esc {r['escaped']:.2f}\nbias {r['cutoff_fluence_bias_1mfp']:.1e}"
            if not r["all_finite"]:
                text = "NaN!"
            ax.text(j, i, text, ha="center", va="center", fontsize=8)
        ax.set_xticks(range(len(als)), [f"{a:g}" for a in als])
        ax.set_yticks(range(len(gs)), [f"{g:g}" for g in gs])
        ax.set_xlabel("albedo")
        ax.set_ylabel("g")
        ax.set_title(f"{scene}, {backend}: max |z| of the 4 moments\n"
                     "(albedo 1: escaped weight, cut-off bias at 1 mfp)", fontsize=9)
        fig.colorbar(im, ax=ax, label="max |(moment - exact) / error|")
    fig.tight_layout()
    return save_figure(fig, path_stem)
