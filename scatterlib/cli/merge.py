"""``scatterlib merge``: combine chunk files of one configuration into one file."""

from __future__ import annotations

import sys
import time

PROGRESS_S = 2.0


def register(sub) -> None:
    p = sub.add_parser("merge", help="combine chunk files (independent streams) into one",
                       description="Combine simulation files of the same configuration and "
                                   "distinct (seed, chunk) streams: photon-weighted means, "
                                   "errors added in quadrature.")
    p.add_argument("inputs", nargs="+", help="simulation HDF5 files")
    p.add_argument("-o", "--output", required=True, help="merged HDF5 file")
    p.set_defaults(func=run)


def run(args) -> int:
    from scatterlib.cli import unwind_on_sigterm

    unwind_on_sigterm()
    from scatterlib.io import check_writable, read_result, write_result
    from scatterlib.merge import merge_results

    check_writable(args.output)
    results, last = [], time.monotonic()
    for k, path in enumerate(args.inputs, 1):
        results.append(read_result(path))
        if time.monotonic() - last >= PROGRESS_S:  # long merges only: one line every 2 s
            last = time.monotonic()
            print(f"merge: read {k}/{len(args.inputs)} files", file=sys.stderr, flush=True)
    merged = merge_results(results, names=list(args.inputs))
    write_result(args.output, merged)
    print(f"merge: {len(results)} files, {merged.attrs['photons']:.4g} photons -> "
          f"{args.output}", file=sys.stderr)
    return 0
