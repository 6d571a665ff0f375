"""Combine results of independent chunks (same configuration, distinct random streams).

Each chunk's bin value is a mean over its N_c photons, so the combined value is the
photon-weighted mean sum(N_c v_c)/N and its standard error is sqrt(sum((N_c/N)^2 e_c^2)),
exact for independent chunks. Scalars combine the same way. ``photons``, ``batches``,
``events`` and ``trace_seconds`` add up; ``chunk`` (and ``seed``, where the inputs' seeds
differ) becomes -1, and ``streams`` lists every (seed, chunk) stream; every other attribute is
the first input's. Merged files merge again (their streams are checked for overlap).
"""

from __future__ import annotations

import json

import numpy as np

from scatterlib.errors import ScatterlibError
from scatterlib.kernel_params import SCALAR_NAMES
from scatterlib.tally import Result, Tally

# settings that may differ between chunks; every other one must agree
FREE_KEYS = {"photons", "seed", "chunk", "threads", "batches"}


def _identity(res: Result) -> dict:
    cfg = json.loads(res.attrs["config"])
    return {k: v for k, v in cfg.items() if k not in FREE_KEYS}


# root attributes merging needs in every input
REQUIRED_ATTRS = ("config", "photons", "batches", "events", "trace_seconds", "seed", "chunk",
                  *SCALAR_NAMES, *(f"{n}_err" for n in SCALAR_NAMES))


def _check_attrs(res: Result, name: str) -> None:
    missing = [k for k in REQUIRED_ATTRS if k not in res.attrs]
    if missing:
        raise ScatterlibError(f"cannot merge {name}: no attribute {missing[0]!r} "
                              "(not a complete simulation file)")
    try:
        json.loads(res.attrs["config"])
    except (TypeError, ValueError):
        raise ScatterlibError(f"cannot merge {name}: its config attribute is not JSON") from None


def _check_bins(res: Result, name: str, first: Result) -> None:
    """Same tallies and bins as the first input (implied by equal settings, unless a file was
    edited)."""
    if set(res.tallies) != set(first.tallies):
        raise ScatterlibError(f"cannot merge {name}: tallies {sorted(res.tallies)} differ from "
                              f"the first input's {sorted(first.tallies)}")
    for ax, a in first.axes.items():
        if ax not in res.axes or not np.array_equal(res.axes[ax].edges, a.edges):
            raise ScatterlibError(f"cannot merge {name}: its {ax} bins differ from the first "
                                  "input's")
    for t, tally in first.tallies.items():
        if res.tallies[t].values.shape != tally.values.shape:
            raise ScatterlibError(f"cannot merge {name}: tally {t} has another shape")


def merge_results(results: list[Result], names: list[str] | None = None) -> Result:
    """Merge results of one configuration and distinct random streams (module docstring).

    Args:
        results: the inputs, at least one.
        names: how to name each input in error messages (default: "input 1", ...).

    Raises:
        ScatterlibError: no inputs, an incomplete input, inputs whose settings or bins
            differ, or a (seed, chunk) stream that appears twice.
    """
    if len(results) < 1:
        raise ScatterlibError("merge needs at least one input file")
    names = list(names) if names is not None else [f"input {i + 1}" for i in range(len(results))]
    for res, name in zip(results, names):
        _check_attrs(res, name)
    ref = _identity(results[0])
    streams = set()
    for res in results:
        ident = _identity(res)
        diff = sorted(k for k in set(ref) | set(ident) if ref.get(k) != ident.get(k))
        if diff:
            raise ScatterlibError(f"cannot merge: inputs differ in {diff[0]} "
                                  f"({ref.get(diff[0])!r} vs {ident.get(diff[0])!r})")
        streams_of = [tuple(s) for s in json.loads(res.attrs.get("streams", "null") or "null")
                      or [[res.attrs["seed"], res.attrs["chunk"]]]]
        for s in streams_of:
            if s in streams:
                raise ScatterlibError(f"cannot merge: random stream seed={s[0]}, chunk={s[1]} "
                                      "appears twice (correlated photons)")
            streams.add(s)
    for res, name in zip(results, names):
        _check_bins(res, name, results[0])
    n = np.array([r.attrs["photons"] for r in results], dtype=float)
    frac = n / n.sum()
    first = results[0]
    tallies = {}
    for name, t in first.tallies.items():
        vals = sum(f * r.tallies[name].values for f, r in zip(frac, results))
        errs = np.sqrt(sum((f * r.tallies[name].errors) ** 2 for f, r in zip(frac, results)))
        tallies[name] = Tally(vals, errs, t.dims, t.units, t.long_name)
    attrs = dict(first.attrs)
    for name in SCALAR_NAMES:
        if not all(name in r.attrs for r in results):  # a file older than the scalar
            attrs.pop(name, None)
            attrs.pop(f"{name}_err", None)
            continue
        attrs[name] = float(sum(f * r.attrs[name] for f, r in zip(frac, results)))
        attrs[f"{name}_err"] = float(np.sqrt(sum((f * r.attrs[f"{name}_err"]) ** 2
                                                 for f, r in zip(frac, results))))
    for key in ("photons", "batches", "events"):
        attrs[key] = int(sum(int(r.attrs[key]) for r in results))
    attrs["trace_seconds"] = float(sum(r.attrs["trace_seconds"] for r in results))
    attrs["chunk"] = -1 if len(results) > 1 else first.attrs["chunk"]
    if len({r.attrs["seed"] for r in results}) > 1:
        attrs["seed"] = -1
    attrs["streams"] = json.dumps(sorted([list(s) for s in streams]))
    cfg = json.loads(first.attrs["config"])
    cfg["photons"] = attrs["photons"]
    cfg["batches"] = attrs["batches"]
    attrs["config"] = json.dumps(cfg, sort_keys=True)
    return Result(tallies=tallies, axes=first.axes, attrs=attrs)
