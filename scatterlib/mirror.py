"""The numba <-> OpenCL function table: the one list of functions both backends define.

numba and OpenCL C cannot share source, so ``scatterlib/kernels/transport.cl`` mirrors the
numba modules function for function: :data:`MIRRORED` names each function, the numba
module that defines it and what it does, in the order both sides define them (rng, phase,
frame, then the tracer). :data:`NUMBA_ONLY` and :data:`OPENCL_ONLY` list the functions that
have no twin, and why. ``tests/unit/test_mirror.py`` fails when a mirrored function is missing on
either side or out of order, when either side defines a function no list names, and when the
table in docs/opencl.md ("Function table") differs from :func:`markdown_table`;
``python -m scatterlib.mirror`` prints that table.
"""

from __future__ import annotations

import re
from typing import NamedTuple


class Mirror(NamedTuple):
    name: str      # the function's name on both sides
    module: str    # the numba module that defines it
    purpose: str   # one line


MIRRORED: tuple[Mirror, ...] = (
    Mirror("mix64", "scatterlib.rng", "SplitMix64 output function (a bijection on 64 bits)"),
    Mirror("mix_gamma", "scatterlib.rng", "odd increment of a split stream"),
    Mirror("photon_stream", "scatterlib.rng", "(state, gamma) of photon i of a run"),
    Mirror("next_uniform", "scatterlib.rng", "advance a stream; uniform double in (0, 1)"),
    Mirror("hg_sample", "scatterlib.phase", "HG sampler: (1 - mu, 1 + mu), cancellation-free"),
    Mirror("hg_cos_sin", "scatterlib.phase", "(cos theta, sin theta) of an HG deflection"),
    Mirror("random_azimuth", "scatterlib.frame", "(cos phi, sin phi) of a uniform azimuth"),
    Mirror("rotate", "scatterlib.frame", "turn a direction by (theta, phi) about itself"),
    Mirror("space_bin", "scatterlib.tracer_numba", "spatial bin and radius of a position"),
    Mirror("direction_bin", "scatterlib.tracer_numba", "(theta, phi) bin of a direction"),
    Mirror("order_rows", "scatterlib.tracer_numba",
           "tally rows of a scattering order: once / multiply scattered, fluence by order"),
    Mirror("score_collision", "scatterlib.tracer_numba",
           "collision estimator: fluence, irradiance, radiance"),
    Mirror("radial_bin", "scatterlib.tracer_numba",
           "radial bin of a distance from the axis or origin (n1 outside)"),
    Mirror("z_bin", "scatterlib.tracer_numba", "z slab of a height (-1 below, n2 above)"),
    Mirror("score_segment", "scatterlib.tracer_numba",
           "track-length estimator: weight x length into one bin's rows"),
    Mirror("score_radial", "scatterlib.tracer_numba",
           "track-length estimator of a piece in one z slab, radial bins outside in"),
    Mirror("score_track", "scatterlib.tracer_numba",
           "track-length estimator of a flight: z pieces in order, no sorting"),
    Mirror("absorbed_weight", "scatterlib.tracer_numba",
           "analog absorption or implicit capture at a collision"),
    Mirror("russian_roulette", "scatterlib.tracer_numba", "unbiased roulette of low weights"),
    Mirror("source_direction", "scatterlib.tracer_numba",
           "first direction: +z (pencil) or isotropic (point)"),
    Mirror("scatter", "scatterlib.tracer_numba",
           "new direction: HG angle, azimuth, rotation"),
    Mirror("record_collision", "scatterlib.tracer_numba",
           "write one collision of a recorded path"),
    Mirror("trace_photon", "scatterlib.tracer_numba",
           "the transport loop of one photon"),
)

NUMBA_ONLY: dict[str, str] = {
    "run_key": "host side: the run's key from (seed, chunk); the kernel receives the key",
    "hg_pdf": "renderer (MIS weights) and tests: the tracer samples the phase function, never evaluates it",
    "uniforms": "tests: the first n uniforms of a photon's stream",
    "hg_one_minus_mu": "tests: vectorised 1 - mu of the sampler",
    "hg_mu": "tests: vectorised mu of the sampler",
    "trace_batches": "batch driver on CPU threads (OpenCL: transport, fold, reduce_photons)",
    "trace_paths": "recorded paths of consecutive photons (OpenCL: transport, RECORD_PATH)",
}

OPENCL_ONLY: dict[str, str] = {
    "load_params": "copy par/ipar into a private struct once per work-item",
    "fixed_point_add": "int64 fixed-point tally add, atom_add or into the work-item's own copy (numba: +=)",
    "total_add": "add to a total's bin only light that is in no order row (the fold adds the order rows)",
    "transport": "kernel: each work-item traces photons i, i + G, ...",
    "score_flights": "kernel (tests): the track-length estimator of given flights",
    "sum_copies": "kernel (private tallies): add the work-items' copies of the tally into the first",
    "fold_bin": "add one bin's fixed-point launch sum to the batch's float64 sum",
    "fold": "kernel: add a launch's fixed-point sums to the batch's float64 sums",
    "fold_orders": "kernel: fold a total's bins with their order bins, the total their integer sum",
    "reduce_photons": "kernel: per-photon records to scalar sums in photon order; overflow flag",
}

NUMBA_MODULES = ("scatterlib.rng", "scatterlib.phase", "scatterlib.frame",
                 "scatterlib.tracer_numba")

FENCE_OPEN = "OPENCL ONLY >>>"
FENCE_CLOSE = "<<< OPENCL ONLY"

_CL_DEF = re.compile(r"^(?:__kernel\s+)?(?:INLINE\s+|inline\s+)?(?:const\s+)?"
                     r"(?:void|int|long|ulong|double|Params)\s+(\w+)\s*\(", re.M)


def fences(source: str) -> list[tuple[int, str]]:
    """(line, "open" or "close") of the fence lines of an OpenCL source: comment lines that
    start with ``/* ====`` and hold ``OPENCL ONLY >>>`` or ``<<< OPENCL ONLY``."""
    out = []
    for lineno, line in enumerate(source.splitlines(), 1):
        if line.startswith("/* ===="):
            if FENCE_OPEN in line:
                out.append((lineno, "open"))
            elif FENCE_CLOSE in line:
                out.append((lineno, "close"))
    return out


def opencl_functions(source: str) -> list[tuple[str, int, bool]]:
    """(name, line, fenced) of every top-level function definition of an OpenCL source, in
    order; ``fenced``: the definition lies inside an OPENCL ONLY fence (:func:`fences`)."""
    out = []
    marks = dict(fences(source))
    fenced = False
    for lineno, line in enumerate(source.splitlines(), 1):
        if lineno in marks:
            fenced = marks[lineno] == "open"
        m = _CL_DEF.match(line)
        if m:
            out.append((m.group(1), lineno, fenced))
    return out


def markdown_table() -> str:
    """The numba <-> OpenCL function table of docs/opencl.md (mirrored functions)."""
    rows = ["| # | function | numba | OpenCL | purpose |", "|---|---|---|---|---|"]
    for i, m in enumerate(MIRRORED, 1):
        path = m.module.replace(".", "/") + ".py"
        rows.append(f"| {i} | `{m.name}` | `{path}` | `kernels/transport.cl` | {m.purpose} |")
    rows += ["", "| function | side | purpose |", "|---|---|---|"]
    rows += [f"| `{n}` | numba only | {p} |" for n, p in NUMBA_ONLY.items()]
    rows += [f"| `{n}` | OpenCL only | {p} |" for n, p in OPENCL_ONLY.items()]
    return "\n".join(rows) + "\n"


if __name__ == "__main__":
    print(markdown_table(), end="")
