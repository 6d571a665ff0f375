"""Run one simulation: configuration in, :class:`~scatterlib.tally.Result` out.

The photons ``0 .. N-1`` of a run are split into ``cfg.batches`` contiguous batches; the
backend traces them (photon ``i`` always uses the random stream of ``(seed, chunk, i)``)
and hands the batches back in order to the accumulator. Progress goes to stderr.
"""

from __future__ import annotations

import datetime as _dt
import sys
import time

import numpy as np

from scatterlib import __version__
from scatterlib.config import SimConfig
from scatterlib.kernel_params import (
    build_params, n_radiance, n_radiance_blocks, n_space, n_spatial_rows,
)
from scatterlib.rng import run_key
from scatterlib.tally import BatchAccumulator, Result, finalize
from scatterlib.theory.cutoff import cutoff_fluence_bias


def batch_layout(photons: int, batches: int) -> tuple[np.ndarray, np.ndarray]:
    """First photon and photon count of each batch (counts differ by at most one)."""
    counts = np.full(batches, photons // batches, dtype=np.int64)
    counts[: photons % batches] += 1
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.int64)
    return starts, counts


def make_backend(cfg: SimConfig, par, ipar):
    if cfg.backend == "numba":
        from scatterlib.tracer_numba import NumbaBackend

        return NumbaBackend(par, ipar, cfg.threads)
    from scatterlib.tracer_opencl import OpenCLBackend

    return OpenCLBackend(par, ipar)


class Progress:
    """Batch progress lines on stderr, at most one every ``every`` seconds."""

    def __init__(self, total: int, enabled: bool, every: float = 2.0):
        self.total, self.enabled, self.every = total, enabled, every
        self.t0 = time.perf_counter()
        self.last = self.t0

    def update(self, done: int, photons: int) -> None:
        now = time.perf_counter()
        if not self.enabled or (now - self.last < self.every and done < self.total):
            return
        self.last = now
        el = now - self.t0
        eta = el / done * (self.total - done)
        print(f"simulate: {done}/{self.total} batches, {photons:.3g} photons, "
              f"{el:.1f} s elapsed, about {eta:.0f} s left", file=sys.stderr, flush=True)


def run_simulation(cfg: SimConfig, progress: bool = False) -> Result:
    """Trace ``cfg.photons`` photons and return normalised tallies with errors."""
    par, ipar = build_params(cfg)
    backend = make_backend(cfg, par, ipar)
    if progress:  # after compiling or building the kernel: tracing starts now
        print(f"simulate: tracing {cfg.batches} batches on {backend.attrs()['device']}",
              file=sys.stderr, flush=True)
    starts, counts = batch_layout(cfg.photons, cfg.batches)
    key = np.uint64(run_key(cfg.seed, cfg.chunk))
    acc = BatchAccumulator(n_spatial_rows(ipar), n_space(ipar),
                           n_radiance_blocks(ipar) * n_radiance(ipar))
    bar = Progress(cfg.batches, progress)
    t0 = time.perf_counter()
    for b, (tal, rad, sc, events) in enumerate(backend.run(key, starts, counts)):
        acc.add(int(counts[b]), tal, rad, sc, events)
        bar.update(b + 1, acc.photons)
    trace_seconds = time.perf_counter() - t0
    result = finalize(cfg, acc)
    result.attrs.update({
        "scene": cfg.scene, "g": cfg.g, "albedo": cfg.albedo, "seed": cfg.seed,
        "chunk": cfg.chunk, "backend": cfg.backend, "estimator": cfg.estimator,
        "weighting": cfg.weighting, "cutoff_radius": cfg.cutoff_radius,
        "include_uncollided": int(cfg.include_uncollided),
        "orders": int(cfg.orders), "order_split": int(cfg.order_split),
        "software_version": __version__,
        "created_utc": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "trace_seconds": trace_seconds, "config": cfg.to_json(),
        # diffusion estimate of phi_R - phi_inf at 1 mfp from the source (theory/cutoff.py)
        "cutoff_fluence_bias": float(cutoff_fluence_bias(1.0, cfg.albedo, cfg.g,
                                                         cfg.cutoff_radius)[()]),
    })
    result.attrs.update(backend.attrs())
    return result
