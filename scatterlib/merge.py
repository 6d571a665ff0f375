"""Combine results of independent chunks (same configuration, distinct random streams).

Each chunk's bin value is a mean over its N_c photons, so the combined value is the
photon-weighted mean sum(N_c v_c)/N and its standard error is sqrt(sum((N_c/N)^2 e_c^2)),
exact for independent chunks. Scalars combine the same way.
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


def merge_results(results: list[Result]) -> Result:
    if len(results) < 1:
        raise ScatterlibError("merge needs at least one input file")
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
    attrs["streams"] = json.dumps(sorted([list(s) for s in streams]))
    cfg = json.loads(first.attrs["config"])
    cfg["photons"] = attrs["photons"]
    cfg["batches"] = attrs["batches"]
    attrs["config"] = json.dumps(cfg, sort_keys=True)
    return Result(tallies=tallies, axes=first.axes, attrs=attrs)
