"""Same seed, same bits: fingerprint the output files of a fixed set of small simulations.

    python scripts/check_bitwise.py --write ref.json          # fingerprints of this tree
    python scripts/check_bitwise.py --compare ref.json        # this tree against a reference
    PYTHONPATH=/path/to/other/tree python scripts/check_bitwise.py --write other.json

Each run goes through ``scatterlib simulate`` (the command line, in-process) into a temporary
HDF5 file; the script prints a SHA-256 of every data set (dtype, shape, bytes, attached
dimension scales), of every attribute of a data set (apart, so that an attribute a newer tree
adds to an unchanged data set, the phi axis's edge layout say, shows as new, not as a changed
data set) and of every root attribute. Attributes that legitimately differ
between two runs of the same configuration (``created_utc``, ``trace_seconds``, ``device``,
``software_version``) are left out; ``config`` (the resolved settings as JSON) is compared
setting by setting. ``--compare`` exits 1 on any difference, 0 when every run matches.

The runs cover both scenes x both backends x both estimators x both weightings, the uncollided
beam in the radiance, and a few extremes, each with about 1e4 photons. Every setting a run
depends on is written out in RUNS, the tally grid included, so a later change of a default
(a new phi grid, say) does not change what is checked; a new setting can be pinned to its
legacy value for every run with ``--set key=value`` (``--set pencil:key=value`` for the
runs of one scene). Data sets, attributes or settings that a
newer tree adds (scattering-order tallies, say) are listed and, with ``--allow-new``, accepted;
anything in the reference that is missing or different is a failure.

Which package is fingerprinted is whatever ``import scatterlib`` finds: set ``PYTHONPATH`` to
another tree's root to fingerprint that tree (the path and its git commit are printed).
OpenCL runs need a device; ``--only numba`` (a substring of the run names) leaves them out.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import subprocess
import sys
import tempfile
from pathlib import Path

IGNORED_ATTRS = ("created_utc", "trace_seconds", "device", "software_version")

# Today's default grids, written out so that the check does not follow a changed default.
PENCIL_GRID = {"rho_max": 1.5, "n_rho": 15, "z_min": -1.0, "z_max": 3.0, "n_z": 40,
               "n_theta": 36, "n_phi": 36}
POINT_GRID = {"r_max": 10.0, "n_r": 50}
COMMON = {"seed": 2024, "chunk": 0, "batches": 8, "threads": 0, "cutoff_radius": 500.0,
          "roulette_threshold": 0.01, "roulette_survival": 0.1, "include_uncollided": False}


def _runs() -> dict[str, dict]:
    runs: dict[str, dict] = {}
    for scene, g, albedo, grid in (("pencil", 0.9, 0.9, PENCIL_GRID),
                                   ("point", 0.5, 0.9, POINT_GRID)):
        for backend in ("numba", "opencl"):
            for est in ("collision", "track-length"):
                for wt in ("implicit", "analog"):
                    photons = 10_000 if wt == "implicit" else 40_000
                    runs[f"{scene}-{backend}-{est}-{wt}"] = dict(
                        COMMON, scene=scene, g=g, albedo=albedo, photons=photons,
                        backend=backend, estimator=est, weighting=wt, grid=grid)
    for backend in ("numba", "opencl"):
        runs[f"pencil-{backend}-uncollided"] = dict(
            COMMON, scene="pencil", g=0.9, albedo=0.9, photons=10_000, backend=backend,
            estimator="collision", weighting="implicit", grid=PENCIL_GRID,
            include_uncollided=True)
        runs[f"pencil-{backend}-backward-chunk3"] = dict(
            COMMON, scene="pencil", g=-0.7, albedo=0.5, photons=10_000, backend=backend,
            estimator="track-length", weighting="implicit", chunk=3, grid=PENCIL_GRID)
        runs[f"pencil-{backend}-conservative"] = dict(
            COMMON, scene="pencil", g=0.99, albedo=1.0, photons=2_000, backend=backend,
            estimator="collision", weighting="implicit", cutoff_radius=20.0,
            grid=dict(PENCIL_GRID, n_theta=18, n_phi=6))
        runs[f"point-{backend}-albedo0"] = dict(
            COMMON, scene="point", g=0.0, albedo=0.0, photons=10_000, backend=backend,
            estimator="track-length", weighting="analog", grid=POINT_GRID)
    return runs


RUNS = _runs()


def _argv(settings: dict, extra: list[str], out: Path) -> list[str]:
    argv = ["simulate", "-o", str(out), "--quiet"]
    for key, value in settings.items():
        if key == "grid":
            argv += [a for k, v in value.items() for a in ("--set", f"grid.{k}={v!r}")]
        else:
            argv += ["--set", f"{key}={json.dumps(value)}"]
    for item in extra:
        scene, sep, assignment = item.partition(":")
        if not sep or "=" in scene:  # key=value: every run
            argv += ["--set", item]
        elif scene == settings["scene"]:  # scene:key=value: that scene's runs only
            argv += ["--set", assignment]
    return argv


def _digest(*parts: bytes) -> str:
    h = hashlib.sha256()
    for p in parts:
        h.update(len(p).to_bytes(8, "little"))
        h.update(p)
    return h.hexdigest()


def _value_bytes(v) -> bytes:
    import numpy as np

    if isinstance(v, bytes):
        return b"bytes:" + v
    if isinstance(v, str):
        return b"str:" + v.encode()
    a = np.asarray(v)
    return f"{a.dtype.str}{a.shape}".encode() + a.tobytes()


def fingerprint(path: Path) -> dict:
    """{'datasets': {name: sha256}, 'attrs': {name: sha256}, 'config': {...}} of one file."""
    import h5py

    out: dict = {"datasets": {}, "dataset_attrs": {}, "attrs": {}, "config": {}}
    with h5py.File(path, "r") as f:
        for name, v in sorted(f.attrs.items()):
            if name in IGNORED_ATTRS:
                continue
            if name == "config":
                out["config"] = json.loads(v.decode() if isinstance(v, bytes) else v)
                continue
            out["attrs"][name] = _digest(_value_bytes(v))
        for name in sorted(f):
            ds = f[name]
            data = ds[()]
            parts = [data.dtype.str.encode(), repr(data.shape).encode(), data.tobytes()]
            for i in range(ds.ndim):
                parts.append(",".join(s.name for s in ds.dims[i].values()).encode())
            out["datasets"][name] = _digest(*parts)
            for k, v in sorted(ds.attrs.items()):
                if k in ("DIMENSION_LIST", "REFERENCE_LIST", "CLASS", "NAME"):
                    continue  # HDF5 dimension-scale bookkeeping; the scales are named above
                out["dataset_attrs"][f"{name}/{k}"] = _digest(k.encode(), _value_bytes(v))
    return out


def run_all(names: list[str], extra: list[str]) -> dict:
    from scatterlib.cli import main

    results = {}
    with tempfile.TemporaryDirectory(prefix="check_bitwise.") as tmp:
        for name in names:
            settings = RUNS[name]
            out = Path(tmp) / f"{name}.h5"
            status = main(_argv(settings, extra, out))
            if status != 0:
                raise SystemExit(f"check_bitwise: error: run {name} failed (status {status})")
            results[name] = fingerprint(out)
            print(f"{name:34s} {_summary(results[name])}", flush=True)
    return results


def _summary(fp: dict) -> str:
    """One hash of everything compared in a run, and the counts behind it."""
    text = json.dumps(fp, sort_keys=True).encode()
    return (f"{len(fp['datasets'])} data sets ({len(fp['dataset_attrs'])} of their "
            f"attributes), {len(fp['attrs'])} attributes, "
            f"sha256 {hashlib.sha256(text).hexdigest()[:16]}")


KINDS = {"datasets": "data set", "dataset_attrs": "data set attribute", "attrs": "attribute",
         "config": "setting"}


def _flat_config(fp: dict) -> dict:
    """``fp`` with its nested settings (the grid) as keys ``grid.KEY``, so that a grid
    setting a newer tree adds shows as a new setting, not as a changed grid."""
    config = {}
    for key, value in fp.get("config", {}).items():
        if isinstance(value, dict):
            config.update({f"{key}.{k}": v for k, v in value.items()})
        else:
            config[key] = value
    return {**fp, "config": config}


def compare(ref: dict, new: dict, allow_new: bool) -> list[str]:
    """Lines describing every difference; empty when ``new`` reproduces ``ref``."""
    problems = []
    for run, r in ref.items():
        if run not in new:
            problems.append(f"{run}: not run in this tree")
            continue
        r, n = _flat_config(r), _flat_config(new[run])
        for kind, what in KINDS.items():
            for key, value in r.get(kind, {}).items():
                if key not in n[kind]:
                    problems.append(f"{run}: {what} {key} missing")
                elif n[kind][key] != value:
                    problems.append(f"{run}: {what} {key} differs")
            for key in sorted(set(n[kind]) - set(r.get(kind, {}))):
                line = f"{run}: new {what} {key}"
                if allow_new:
                    print(f"  (accepted) {line}")
                else:
                    problems.append(line)
    return problems


def _tree_description() -> dict:
    import scatterlib

    root = Path(scatterlib.__file__).resolve().parent.parent
    try:
        commit = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], check=True,
                                capture_output=True, text=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain",
                                "--untracked-files=no"], check=True, capture_output=True,
                               text=True).stdout.strip() != ""
    except (OSError, subprocess.CalledProcessError):
        commit, dirty = "unknown", False
    return {"tree": str(root), "commit": commit + (" (modified)" if dirty else "")}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    mode = ap.add_mutually_exclusive_group()
    mode.add_argument("--write", metavar="JSON", help="write this tree's fingerprints here")
    mode.add_argument("--compare", metavar="JSON", help="compare this tree with a reference")
    ap.add_argument("--only", help="comma list of substrings of run names (e.g. numba)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="extra setting for every run (pin a new option to its legacy value); "
                         "SCENE:KEY=VALUE for the runs of one scene, e.g. "
                         "pencil:grid.phi_edges=legacy")
    ap.add_argument("--allow-new", action="store_true",
                    help="accept data sets, attributes and settings the reference lacks")
    ap.add_argument("--list", action="store_true", help="list the runs and exit")
    args = ap.parse_args(argv)
    if args.list:
        for name, settings in RUNS.items():
            print(name, json.dumps(settings, sort_keys=True))
        return 0
    tree = _tree_description()
    print(f"check_bitwise: scatterlib from {tree['tree']} at {tree['commit']}", flush=True)
    ref = None
    if args.compare:
        try:
            ref = json.loads(Path(args.compare).read_text())
        except (OSError, ValueError) as exc:
            print(f"check_bitwise: error: cannot read {args.compare}: {exc}", file=sys.stderr)
            return 2
        print(f"check_bitwise: reference {args.compare} from {ref['tree']} at {ref['commit']}")
        unknown = sorted(set(ref["runs"]) - set(RUNS))
        if unknown:
            print(f"check_bitwise: error: reference run {unknown[0]} is not in RUNS",
                  file=sys.stderr)
            return 2
        names = [n for n in RUNS if n in ref["runs"]]
    else:
        names = list(RUNS)
    if args.only:
        names = [n for n in names if any(o in n for o in args.only.split(","))]
    results = run_all(names, args.set)
    if args.write:
        Path(args.write).write_text(json.dumps({**tree, "runs": results}, indent=1,
                                               sort_keys=True) + "\n")
        print(f"check_bitwise: wrote {len(results)} fingerprints to {args.write}")
    if ref is not None:
        chosen = {n: ref["runs"][n] for n in names}  # --only narrows the reference too
        problems = compare(chosen, results, args.allow_new)
        for line in problems:
            print(f"  DIFFERS {line}")
        n = sum(len(_flat_config(r).get(kind, {})) for r in chosen.values() for kind in KINDS)
        if problems:
            print(f"check_bitwise: {len(problems)} differences")
            return 1
        print(f"check_bitwise: all {len(chosen)} runs bitwise identical "
              f"({n} data sets, attributes and settings compared)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
