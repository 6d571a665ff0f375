"""The fluence by scattering order of a pencil-beam file: shares per bin and per region, the
infinite-medium all-space shares they tend to, and where the once-scattered light dominates.

Every number here comes from :func:`order_parts` (the uncollided beam and the light scattered
once, twice, ..., K or more times, or once and twice or more without ``order_split``):

- :func:`order_shares`: each order's share of the fluence, bin by bin (the validation maps);
- :func:`region_share_rows`: each order's fluence integrated over a region, ∫φ_k dV = Σ_i φ_k,i V_i
  (the tallies are bin averages), and its share of the region's fluence, with conservative
  1-sigma errors (below), next to the infinite medium's all-space values: the light scattered
  exactly k times has ∫φ_k dV = a^k over all space (k flights of weight a^0 ... each of mean
  length 1/σt = 1 and weight a^k, collision density σt φ), so its share of the total
  ∫φ dV = 1/(1 - a) is a^k (1 - a); k or more times: a^k/(1 - a) and share a^k;
- :func:`single_dominance_rows`: how far from the source the once-scattered light carries more
  fluence than all higher orders together, along the axis and across the beam.

Regions (bins chosen by their centres): ``near``, r = sqrt(rho^2 + z^2) < NEAR_RADIUS (the lobe
study's "near the source"); ``axis``, the innermost rho column (all z); ``grid``, every tallied
bin.

Errors: the files hold the standard error of each bin, not the covariance between bins (one
photon scores in many bins, so neighbours are positively correlated). For a sum with weights
w_i >= 0, sd(Σ w_i X_i) <= Σ w_i sd(X_i) whatever the correlations (Cauchy-Schwarz), so the
``_err`` columns are upper bounds of the standard error; a test with |x - exact| < z * bound has
a false-alarm rate at most that of a Gaussian at z sigma. For a share s = I_k/I,
sd(s) ~ sd(I_k - s I)/I <= (sd(I_k) + s sd(I))/I (first order).
"""

from __future__ import annotations

import numpy as np

from scatterlib.errors import ScatterlibError
from scatterlib.grid import cylinder_volumes

SHARE_TABLE = "order_shares.csv"  # per-point tables of `scatterlib validate`, gathered by summarize
DOMINANCE_TABLE = "single_dominance.csv"
NEAR_RADIUS = 1.0  # mfp: "near the source", bins with centre sqrt(rho^2 + z^2) below it
REGIONS = ("near", "axis", "grid")
REGION_TITLES = {"near": f"near the source, r < {NEAR_RADIUS:g} mfp",
                 "axis": "innermost ρ column (the beam axis)", "grid": "whole tallied grid"}
DOMINANCE_DEPTH = 1.0  # mfp: the depth of the radial single = multiple crossing
RESOLVED = 0.3  # relative error of single/multiple below which a crossing counts as resolved

SHARE_COLUMNS = ("g", "albedo", "region", "n_bins", "order", "or_more", "label", "integral",
                 "integral_err", "share", "share_err", "all_space_integral", "all_space_share",
                 "fraction_of_all_space", "region_integral", "region_integral_err", "file")
SHARE_DESCRIPTION = (
    "Fluence by scattering order (order 0: uncollided; or_more 1: that many times or more) "
    "integrated over a region of the pencil grid, integral = sum of bin value x bin volume "
    "[mfp per unit source power], and its share of the region's fluence (region_integral). "
    f"Regions by bin centre: near = r < {NEAR_RADIUS:g} mfp, axis = innermost rho column, "
    "grid = all bins. _err: upper bounds of the 1-sigma errors (sum of bin errors x volumes; "
    "bins are correlated). all_space_*: infinite medium over all space, a^k and a^k (1 - a) "
    "(or more: a^k/(1 - a) and a^k); fraction_of_all_space = integral / all_space_integral.")
DOMINANCE_COLUMNS = ("g", "albedo", "direction", "along", "distance", "status", "resolved",
                     "first_centre", "last_centre", "file")
DOMINANCE_DESCRIPTION = (
    "Where the once-scattered light carries as much fluence as all higher orders together "
    "(fluence_single = fluence_multiple): direction axis = depth z along the innermost rho "
    f"column (z > 0), radial = distance rho across the beam in the z row holding z = "
    f"{DOMINANCE_DEPTH:g} mfp; distance interpolated linearly in ln(single/multiple) between "
    "bin centres at the first change from single to multiple dominance going outward. status: "
    "crossed; single_throughout (single dominates to the grid's last centre: distance is that "
    "centre, a lower bound); multiple_throughout (multiple dominates from the first centre on: "
    f"distance is that centre, an upper bound). resolved: the ratio known to {RESOLVED:.0%} in "
    "both bins of the crossing (or in the bin that bounds it).")


def _values(t, name):
    return np.asarray(t[name].values, float), np.asarray(t[name].errors, float)


def order_parts(result):
    """The fluence by scattering order of a file with order tallies.

    Args:
        result: a pencil-scene (or point-scene with orders) :class:`scatterlib.io.Result`.

    Returns:
        dict with ``labels`` (one per order), ``orders`` (the order k of each part: 0 for the
        uncollided light), ``or_more`` (True for the last, open-ended part: k or more times),
        ``parts`` and ``errors`` (arrays [part, *spatial]) and ``total``, ``total_err`` (the
        ``fluence`` tally; the parts sum to it bin by bin, to rounding).

    Raises:
        ScatterlibError: the file has no scattering-order tallies (``fluence_single``).
    """
    t = result.tallies
    if "fluence_single" not in t or "fluence_uncollided" not in t:
        raise ScatterlibError("the file has no scattering-order tallies (setting orders)")
    total, total_err = _values(t, "fluence")
    unc, unc_err = _values(t, "fluence_uncollided")
    if "fluence_order" in t:
        fo, fo_err = _values(t, "fluence_order")
        k = fo.shape[0]
        parts, errors = [unc, *fo], [unc_err, *fo_err]
        labels = ["uncollided", "once scattered"] + [f"{n} times" for n in range(2, k)] + [f"{k} or more times"]
    else:
        single, single_err = _values(t, "fluence_single")
        multiple, multiple_err = _values(t, "fluence_multiple")
        k = 2
        parts, errors = [unc, single, multiple], [unc_err, single_err, multiple_err]
        labels = ["uncollided", "once scattered", "twice or more"]
    return {"labels": labels, "orders": list(range(k + 1)), "or_more": [False] * k + [True],
            "parts": np.stack(parts), "errors": np.stack(errors), "total": total, "total_err": total_err}


def order_shares(result) -> tuple[list[str], np.ndarray]:
    """(labels, shares[k, rho, z]): each scattering order's share of the fluence (the uncollided
    beam, once, twice, ..., K or more times scattered with ``fluence_order``; otherwise the
    uncollided, once and multiply scattered light). The shares sum to 1 in every bin with light.

    Raises:
        ScatterlibError: the file has no order tallies (``fluence_single``).
    """
    p = order_parts(result)
    total = p["total"]
    with np.errstate(divide="ignore", invalid="ignore"):
        shares = np.where(total > 0, p["parts"] / np.where(total > 0, total, 1.0), np.nan)
    return p["labels"], shares


def bin_volumes(result) -> np.ndarray:
    """Volumes pi (rho_hi^2 - rho_lo^2)(z_hi - z_lo) of the pencil grid's bins, [rho, z]."""
    return cylinder_volumes(result.axes["rho"].edges, result.axes["z"].edges)


def region_masks(result) -> dict[str, np.ndarray]:
    """Boolean [rho, z] masks of :data:`REGIONS` (bins chosen by their centres)."""
    rho, z = np.meshgrid(result.axes["rho"].centres, result.axes["z"].centres, indexing="ij")
    axis = np.zeros(rho.shape, bool)
    axis[0] = True
    return {"near": np.hypot(rho, z) < NEAR_RADIUS, "axis": axis, "grid": np.ones(rho.shape, bool)}


def all_space(order: int, or_more: bool, albedo: float) -> tuple[float, float]:
    """(∫φ_k dV, its share of ∫φ dV) over all space in the infinite medium, unit source power:
    a^k and a^k (1 - a) for exactly k scatterings, a^k/(1 - a) and a^k for k or more."""
    from scatterlib.theory import scattering_order_probability

    if not 0.0 <= albedo < 1.0:
        raise ScatterlibError(f"all-space order shares need albedo < 1 (got {albedo})")
    p = float(scattering_order_probability(order, albedo))
    return (albedo ** order / (1.0 - albedo), albedo ** order) if or_more else (albedo ** order, p)


def region_share_rows(result, file: str = "") -> list[dict]:
    """One row per (region, order): the region integral of the order's fluence and its share,
    with upper bounds of their errors, and the all-space values (columns :data:`SHARE_COLUMNS`).

    Raises:
        ScatterlibError: not a pencil file with order tallies, or albedo >= 1.
    """
    if result.attrs.get("scene") != "pencil":
        raise ScatterlibError("order shares by region need a pencil-scene file")
    p = order_parts(result)
    g, a = float(result.attrs["g"]), float(result.attrs["albedo"])
    vol = bin_volumes(result)
    rows = []
    for region, mask in region_masks(result).items():
        w = np.where(mask, vol, 0.0)
        total = float(np.sum(w * p["total"]))
        total_err = float(np.sum(w * p["total_err"]))  # Cauchy-Schwarz bound (module docstring)
        for k, more, label, part, err in zip(p["orders"], p["or_more"], p["labels"], p["parts"], p["errors"]):
            integral, integral_err = float(np.sum(w * part)), float(np.sum(w * err))
            share = integral / total if total > 0 else np.nan
            share_err = (integral_err + share * total_err) / total if total > 0 else np.nan
            exact, exact_share = all_space(k, more, a)
            rows.append({"g": g, "albedo": a, "region": region, "n_bins": int(mask.sum()), "order": k,
                         "or_more": int(more), "label": label, "integral": integral,
                         "integral_err": integral_err, "share": share, "share_err": share_err,
                         "all_space_integral": exact, "all_space_share": exact_share,
                         "fraction_of_all_space": integral / exact if exact > 0 else np.nan,
                         "region_integral": total, "region_integral_err": total_err, "file": file})
    return rows


def crossing(x, single, multiple, rel_err) -> tuple[float, str, bool]:
    """Where single = multiple along increasing ``x`` (bin centres).

    Returns:
        (distance, status, resolved): the first change of sign of ln(single/multiple) from + to
        - going outward, interpolated linearly in the log ratio, status ``crossed``; or the last
        centre with ``single_throughout``, or the first with ``multiple_throughout``; NaN and
        ``no_light`` where no bin holds both. ``resolved``: ``rel_err`` (of the ratio) below
        :data:`RESOLVED` in the bins that fix the answer.
    """
    ok = (single > 0) & (multiple > 0)
    x, rel = np.asarray(x, float)[ok], np.asarray(rel_err, float)[ok]
    if x.size == 0:
        return float("nan"), "no_light", False
    lr = np.log(single[ok] / multiple[ok])
    if lr[0] <= 0:
        return float(x[0]), "multiple_throughout", bool(rel[0] < RESOLVED)
    below = np.nonzero(lr <= 0)[0]
    if below.size == 0:
        return float(x[-1]), "single_throughout", bool(rel[-1] < RESOLVED)
    j = int(below[0])
    x0, x1, l0, l1 = x[j - 1], x[j], lr[j - 1], lr[j]
    return float(x0 + (x1 - x0) * l0 / (l0 - l1)), "crossed", bool(max(rel[j - 1], rel[j]) < RESOLVED)


def single_dominance_rows(result, file: str = "") -> list[dict]:
    """Where once-scattered light stops dominating: along the axis (innermost rho column, z > 0)
    and across the beam (the z row holding :data:`DOMINANCE_DEPTH`); columns
    :data:`DOMINANCE_COLUMNS`. A depth outside the grid gives no radial row.

    Raises:
        ScatterlibError: the file has no order tallies.
    """
    t = result.tallies
    if "fluence_single" not in t:
        raise ScatterlibError("the file has no scattering-order tallies (setting orders)")
    g, a = float(result.attrs["g"]), float(result.attrs["albedo"])
    re, ze = result.axes["rho"].edges, result.axes["z"].edges
    rc, zc = result.axes["rho"].centres, result.axes["z"].centres
    s, s_err = _values(t, "fluence_single")
    m, m_err = _values(t, "fluence_multiple")
    with np.errstate(divide="ignore", invalid="ignore"):
        rel = np.hypot(s_err / s, m_err / m)
    cuts = []
    deep = zc > 0
    if deep.any():
        cuts.append(("axis", f"rho < {re[1]:g} mfp", zc[deep], s[0, deep], m[0, deep], rel[0, deep]))
    row = np.searchsorted(ze, DOMINANCE_DEPTH, side="right") - 1
    if 0 <= row < zc.size:
        cuts.append(("radial", f"{ze[row]:g} < z < {ze[row + 1]:g} mfp", rc, s[:, row], m[:, row], rel[:, row]))
    rows = []
    for direction, along, x, si, mi, ri in cuts:
        dist, status, resolved = crossing(x, si, mi, ri)
        rows.append({"g": g, "albedo": a, "direction": direction, "along": along, "distance": dist,
                     "status": status, "resolved": int(resolved), "first_centre": float(x[0]),
                     "last_centre": float(x[-1]), "file": file})
    return rows
