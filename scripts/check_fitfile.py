"""Check that two source trees write the same fit files: every variable, every attribute.

    python scripts/check_fitfile.py BASE_TREE [--work DIR] [--photons 2e5]

Traces one small pencil simulation (this tree's ``scatterlib simulate``, coarse grid), then
runs ``scatterlib fit`` on it twice per case, once with ``PYTHONPATH=BASE_TREE`` (e.g. a
``git worktree add /tmp/base a8eac24``) and once with this tree, with the same Python, and
compares the two fit files:

- the same data sets, each with the same dtype, shape and bytes (NaN payloads included),
  the same attributes (values compared exactly), and the same dimension scales attached;
- the same root attributes.

Then the readers: ``scatterlib summarize``, ``scatterlib study lobe-errors`` and ``scatterlib
study extremes`` read the same fit file in both trees; their tables must be byte-identical.

Allowed differences in the fit files, each reported: the root attribute ``fit_seconds`` (wall time), and the
source's name for the master's report in ``long_name`` texts ("seed report" became "the
master's report"): a ``long_name`` passes if it equals the old one after that substitution.
Exit status 0 when the files agree, 1 otherwise.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile

import numpy as np

HERE = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

# (name, fit options): MCMC in a few bins with the defaults, the default MCMC bins (coarse
# sub-grid + figure bins) in 2 worker processes, and the other residual and zero-bin policies.
# Later options win, so "--jobs 2" overrides the "--jobs 1" put first.
CASES = [
    ("lsq+mcmc", ["--mcmc", "list", "--mcmc-bin", "1,3", "--mcmc-bin", "3,5", "--mcmc-bin", "4,8",
                  "--mcmc-max-steps", "1000", "--seed", "7"]),
    ("default-mcmc+2jobs", ["--mcmc", "default", "--mcmc-max-steps", "400", "--mcmc-variants", "fixed",
                            "--models", "sg", "--jobs", "2"]),
    ("log+exclude", ["--residuals", "log", "--zero-bins", "exclude", "--mcmc", "none",
                     "--models", "de", "--variants", "free"]),
]
RENAMED = [("(seed report)", "(the master's report)")]
VOLATILE_ROOT = {"fit_seconds"}


def run(cmd, pythonpath, cwd):
    """Run ``scatterlib CMD`` with the package imported from ``pythonpath``; returns its path.

    Runs in ``cwd`` (not a source tree): ``python -m`` puts the working folder first on sys.path.
    """
    env = dict(os.environ, PYTHONPATH=pythonpath, MPLBACKEND="Agg")
    where = subprocess.run([sys.executable, "-c", "import scatterlib; print(scatterlib.__file__)"],
                           env=env, cwd=cwd, capture_output=True, text=True, check=True).stdout.strip()
    print(f"$ PYTHONPATH={pythonpath} python -m scatterlib {' '.join(cmd)}\n  [{where}]", flush=True)
    subprocess.run([sys.executable, "-m", "scatterlib", *cmd], env=env, cwd=cwd, check=True)
    return where


def _same_value(a, b):
    """Same dtype, shape and bytes (strings: the same strings)."""
    a, b = np.asarray(a), np.asarray(b)
    if a.dtype != b.dtype or a.shape != b.shape:
        return False
    if a.dtype.kind == "O":
        return a.tolist() == b.tolist()
    return a.tobytes() == b.tobytes()


def _storage(ds):
    return (ds.dtype.str, ds.chunks, ds.compression, ds.compression_opts, ds.shuffle, ds.fillvalue)


def _scales(ds):
    return [tuple(s.name for s in dim.values()) for dim in ds.dims]


def compare(base_path, head_path):
    """(problems, notes, n_datasets, n_attributes) for two fit files."""
    import h5py

    problems, notes, n_attrs = [], [], 0
    with h5py.File(base_path, "r") as fa, h5py.File(head_path, "r") as fb:
        na, nb = set(fa), set(fb)
        for name in sorted(na ^ nb):
            problems.append(f"data set {name} only in {'base' if name in na else 'head'}")
        for name in sorted(na & nb):
            a, b = fa[name], fb[name]
            if not _same_value(a[()], b[()]):
                problems.append(f"{name}: values differ ({a.dtype}{a.shape} vs {b.dtype}{b.shape})")
            if _storage(a) != _storage(b):
                problems.append(f"{name}: storage {_storage(a)} vs {_storage(b)}")
            if _scales(a) != _scales(b):
                problems.append(f"{name}: dimension scales {_scales(a)} vs {_scales(b)}")
            ka, kb = set(a.attrs) - {"DIMENSION_LIST", "REFERENCE_LIST"}, set(b.attrs) - {"DIMENSION_LIST", "REFERENCE_LIST"}
            for k in sorted(ka ^ kb):
                problems.append(f"{name}: attribute {k} only in {'base' if k in ka else 'head'}")
            for k in sorted(ka & kb):
                n_attrs += 1
                va, vb = a.attrs[k], b.attrs[k]
                if _same_value(va, vb):
                    continue
                if k == "long_name" and isinstance(va, str):
                    renamed = va
                    for old, new in RENAMED:
                        renamed = renamed.replace(old, new)
                    if renamed == vb:
                        notes.append(f"{name}.long_name: {va!r} -> {vb!r}")
                        continue
                problems.append(f"{name}.{k}: {va!r} vs {vb!r}")
        ka, kb = set(fa.attrs), set(fb.attrs)
        for k in sorted(ka ^ kb):
            problems.append(f"root attribute {k} only in {'base' if k in ka else 'head'}")
        for k in sorted(ka & kb):
            n_attrs += 1
            if k in VOLATILE_ROOT:
                notes.append(f"root {k}: {fa.attrs[k]:.3g} vs {fb.attrs[k]:.3g} (wall time, not compared)")
            elif not _same_value(fa.attrs[k], fb.attrs[k]):
                problems.append(f"root attribute {k}: {fa.attrs[k]!r} vs {fb.attrs[k]!r}")
        return problems, notes, len(na & nb), n_attrs


READER_TABLES = [
    ("summarize", lambda sim, fit, out: ["summarize", "--fits", fit, "--out-dir", out, "--quiet"],
     "lobe_models.csv"),
    ("lobe-errors", lambda sim, fit, out: ["study", "lobe-errors", fit, "--bin", "1,3", "--bin", "3,5",
                                           "--variant", "free", "--out-dir", out], "lobe_errors.csv"),
    ("extremes", lambda sim, fit, out: ["study", "extremes", sim, "--fits", fit, "--out-dir", out],
     "extremes.csv"),
]


def check_readers(sim, fit, base, work) -> bool:
    """Run every fit-file reader on ``fit`` in both trees; True when a table differs."""
    failed = False
    for name, argv, table in READER_TABLES:
        text = {}
        for label, tree in (("base", base), ("head", HERE)):
            out = os.path.join(work, f"{name}_{label}")
            run(argv(sim, fit, out), tree, work)
            with open(os.path.join(out, table), "rb") as fh:
                text[label] = fh.read()
        same = text["base"] == text["head"]
        print(f"reader {name}: {table} ({len(text['head'])} bytes) {'identical' if same else 'DIFFERS'}")
        failed |= not same
    return failed


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("base", help="source tree of the base commit")
    ap.add_argument("--work", help="working folder (default: a new temporary one)")
    ap.add_argument("--photons", default="2e5")
    a = ap.parse_args()
    work = a.work or tempfile.mkdtemp(prefix="check_fitfile.")
    os.makedirs(work, exist_ok=True)
    base = os.path.abspath(a.base)
    sim = os.path.join(work, "pencil.h5")
    run(["simulate", "--scene", "pencil", "--g", "0.9", "--albedo", "0.5", "--photons", a.photons,
         "--seed", "3", "--batches", "16", "--set", "grid.n_rho=6", "--set", "grid.n_z=10",
         "--set", "grid.n_theta=18", "--set", "grid.n_phi=18", "-o", sim, "--quiet"], HERE, work)
    failed = False
    paths_of = {}
    for name, opts in CASES:
        paths = paths_of[name] = {}
        for label, tree in (("base", base), ("head", HERE)):
            paths[label] = os.path.join(work, f"fit_{name}_{label}.h5")
            where = run(["fit", sim, "-o", paths[label], "--jobs", "1", "-q", *opts], tree, work)
            if not where.startswith(tree):
                sys.exit(f"check_fitfile: {label} imported scatterlib from {where}, not from {tree}")
        problems, notes, nd, na = compare(paths["base"], paths["head"])
        print(f"case {name}: {nd} data sets and {na} attributes compared, "
              f"{len(problems)} differences, {len(notes)} allowed")
        for n in notes:
            print(f"  allowed: {n}")
        for p in problems:
            print(f"  DIFFERS: {p}")
        failed |= bool(problems)
    failed |= check_readers(sim, paths_of["lsq+mcmc"]["base"], base, work)
    print("check_fitfile: " + ("FAILED" if failed else
                               "the fit files agree in every variable and attribute, the readers' tables byte for byte"))
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
