"""``scatterlib inspect``: what a person needs to know about a simulation file."""

from __future__ import annotations

import numpy as np


def register(sub) -> None:
    p = sub.add_parser("inspect", help="summarise a simulation HDF5 file",
                       description="Print scene, parameters, tallies (shapes, units), "
                                   "totals, energy balance and the absorption moments "
                                   "against their exact values.")
    p.add_argument("file", help="HDF5 file written by scatterlib simulate or merge")
    p.set_defaults(func=run)


def grid_absorption(result) -> float:
    """Integral of sigma_a phi dV over the tally grid (absorbed weight inside the grid)."""
    from scatterlib.grid import cylinder_volumes, shell_volumes

    ax = result.axes
    phi = result.tallies["fluence"].values
    if result.attrs["scene"] == "pencil":
        vol = cylinder_volumes(ax["rho"].edges, ax["z"].edges)
    else:
        vol = shell_volumes(ax["r"].edges)
    return float((1.0 - result.attrs["albedo"]) * np.sum(phi * vol))


def _axis_text(name, ax) -> str:
    if name == "order":
        return f"order 1 .. {ax.size} (the last: {ax.size} or more scatterings)"
    text = f"{name} {ax.size} bins in [{ax.edges[0]:.4g}, {ax.edges[-1]:.4g}] {ax.units}"
    if "edges_layout" in ax.attrs:
        text += f" ({ax.attrs['edges_layout']})"
    return text


def _pm(v, e) -> str:
    return f"{v:.6g} ± {e:.2g}"


def summary_lines(path: str) -> list[str]:
    from scatterlib.io import read_result
    from scatterlib.moments import exact_moments

    res = read_result(path)
    a = res.attrs
    rate = a["events"] / max(a["trace_seconds"], 1e-12)
    out = [
        f"file:       {path}",
        f"scene:      {a['scene']}   backend {a['backend']} ({a.get('device', '?')})   "
        f"scatterlib {a['software_version']}, created {a['created_utc']}",
        f"parameters: g = {a['g']}, albedo = {a['albedo']}, photons = {a['photons']:.6g}, "
        f"seed = {a['seed']}, chunk = {a['chunk']}",
        f"method:     {a['estimator']} estimator (fluence), {a['weighting']} weighting, "
        f"{a['batches']} batches, cut-off radius {a['cutoff_radius']:g} mfp",
        f"tracing:    {a['events']:.4g} collisions in {a['trace_seconds']:.2f} s "
        f"({rate / 1e6:.1f} M collisions/s)",
        "grid:       " + "; ".join(_axis_text(n, ax) for n, ax in res.axes.items()),
        "tallies:",
    ]
    for name, t in res.tallies.items():
        v = t.values
        nz = v != 0
        rel = np.median(t.errors[nz] / np.abs(v[nz])) if nz.any() else float("nan")
        out.append(f"  {name:24s} {str(v.shape):18s} {t.units:13s} "
                   f"min {v.min():.3g}, max {v.max():.3g}, median rel. error {rel:.2g}"
                   f"   ({t.long_name})")
    absorbed, escaped = a["absorbed"], a["escaped"]
    total_err = float(np.hypot(a["absorbed_err"], a["escaped_err"]))
    inside = absorbed - a["absorbed_outside_grid"]
    out += [
        "totals (per source photon):",
        f"  absorbed                  {_pm(absorbed, a['absorbed_err'])}",
        f"  escaped (r > cut-off)     {_pm(escaped, a['escaped_err'])}",
        f"  absorbed + escaped        {_pm(absorbed + escaped, total_err)}   (exact: 1; "
        f"{(absorbed + escaped - 1) / max(total_err, 1e-300):+.1f} sigma)",
        f"  integral sigma_a phi dV over the grid  {grid_absorption(res):.6g}   "
        f"(absorbed inside the grid: {inside:.6g})",
        f"  cut-off bias of the fluence at 1 mfp (diffusion estimate, theory/cutoff.py): "
        f"{a.get('cutoff_fluence_bias', float('nan')):.3g} mfp^-2",
        "moments of the absorption position (docs/physics.md, Exact moments):",
    ]
    exact = exact_moments(a["scene"], a["albedo"], a["g"])
    for name in ("mean_z", "mean_z2", "mean_rho2", "mean_r2"):
        v, e = a[name], a[f"{name}_err"]
        if exact is None:
            ref = "exact: undefined at albedo 1"
        else:
            x = exact[name]
            dev = (v - x) / e if e > 0 else (0.0 if v == x else float("inf"))
            ref = f"exact {x:.6g}   ({dev:+.1f} sigma)"
        out.append(f"  {name:10s} {_pm(v, e):24s} {ref}")
    if escaped > 0 and exact is not None:
        out.append("  note: weight escaped through the cut-off sphere, so the moments "
                   "are biased low")
    out += _scatterings_lines(a)
    return out


def _scatterings_lines(a: dict) -> list[str]:
    """mean_scatterings against albedo / (1 - albedo) (docs/physics.md, Scattering orders)."""
    from scatterlib.theory import mean_scatterings

    if "mean_scatterings" not in a:
        return ["scatterings: the file predates the mean_scatterings attribute"]
    v, e = a["mean_scatterings"], a["mean_scatterings_err"]
    head = "scatterings per source photon, weighted by absorbed weight (docs/physics.md):"
    if a["albedo"] >= 1:
        return [head, f"  mean_scatterings {_pm(v, e):24s} exact: infinite at albedo 1 "
                "(nothing is absorbed; only the cut-off sphere ends photons)"]
    x = mean_scatterings(a["albedo"])
    dev = (v - x) / e if e > 0 else (0.0 if v == x else float("inf"))
    lines = [head, f"  mean_scatterings {_pm(v, e):24s} exact albedo/(1 - albedo) = {x:.6g}"
                   f"   ({dev:+.1f} sigma)"]
    if a["escaped"] > 0:
        lines.append("  note: escaped weight is not counted (it was not absorbed), so the "
                     "mean is biased low")
    return lines


def run(args) -> int:
    print("\n".join(summary_lines(args.file)))
    return 0
