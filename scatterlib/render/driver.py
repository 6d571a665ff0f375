"""Render a scene: batches of samples, fixed spp or a time limit, progress on stderr.

The path tracer renders sample s of pixel p from the random stream (seed, p, s); the light
tracer photon i from (seed, i) (distinct run keys for the two). Batches (rounds) of m
samples per pixel (light tracer: m x npix photons) are independent; their spread gives
``image_err`` (:class:`~scatterlib.render.film.BatchFilm`). A fixed-spp render is
bitwise identical for any number of threads; a time-limited one stops after the batch in
which the time runs out (its samples are those of a fixed-spp render of the spp it reached,
split into other batches).
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import json
import signal
import sys
import threading
import time as _time

import numpy as np

from scatterlib import __version__
from scatterlib.errors import ScatterlibError
from scatterlib.render import layout as L
from scatterlib.render.film import BatchFilm, Image
from scatterlib.render.scene import Scene, pack
from scatterlib.rng import run_key

NCHUNK = 16            # light-tracer image buffers (fixed: results independent of threads)
CALL_PATHS = 1 << 15   # paths per kernel call (bounds the delay of Ctrl-C)


class _Pass:
    """One integrator's share of the image: its packed scene, kernel and film."""

    def __init__(self, scene: Scene, method: str, seed: int):
        self.method = method
        self.pk = pack(scene, method)
        W, H = scene.camera.resolution
        self.npix = W * H
        self.key = np.uint64(run_key(seed, 0 if method == "path" else 1))
        self.film = BatchFilm(self.npix)
        self.paths = 0
        self.counts = np.zeros(L.N_COUNT, dtype=np.int64)

    def _args(self):
        p = self.pk
        return (p.cam, p.shp_i, p.shp_f, p.med, p.lgt_i, p.lgt_f, p.tri, p.bvh_f, p.bvh_i,
                p.par, p.ipar)

    def warm(self) -> None:
        """Compile or load the kernel (a call that does no work)."""
        if self.method == "path":
            from scatterlib.render.integrators.path import render_pixels

            render_pixels(self.key, 0, 0, 0, 0, np.zeros((self.npix, 3)),
                          np.zeros((self.npix, L.N_COUNT), dtype=np.int64), *self._args())
        else:
            from scatterlib.render.integrators.light import render_photons

            render_photons(self.key, 0, 0, np.zeros((NCHUNK, self.npix, 3)),
                           np.zeros((NCHUNK, L.N_COUNT), dtype=np.int64), *self._args())

    def run(self, s0: int, m: int) -> None:
        """Batch of samples s0 .. s0+m-1 per pixel (or m * npix photons)."""
        if self.method == "path":
            from scatterlib.render.integrators.path import render_pixels

            out = np.zeros((self.npix, 3))
            cnt = np.zeros((self.npix, L.N_COUNT), dtype=np.int64)
            ms = min(m, CALL_PATHS // 16)     # samples per call, then pixels per call
            step = max(16, CALL_PATHS // ms)  # (>= 16 pixels: every thread has work)
            for a in range(s0, s0 + m, ms):
                k = min(ms, s0 + m - a)
                for p0 in range(0, self.npix, step):
                    render_pixels(self.key, a, k, p0, min(self.npix, p0 + step), out, cnt,
                                  *self._args())
            self.counts += cnt.sum(axis=0)
            self.film.add(out, m)
        else:
            from scatterlib.render.integrators.light import render_photons

            n = m * self.npix
            first = s0 * self.npix
            img = np.zeros((NCHUNK, self.npix, 3))
            cnt = np.zeros((NCHUNK, L.N_COUNT), dtype=np.int64)
            step = CALL_PATHS * NCHUNK // 4
            for a in range(0, n, step):
                render_photons(self.key, first + a, min(step, n - a), img, cnt, *self._args())
            total = np.zeros((self.npix, 3))
            for c in range(NCHUNK):          # fixed order: deterministic sums
                total += img[c]
            self.counts += cnt.sum(axis=0)
            self.film.add(total, n)          # pixel value = sum of splats / photons
        self.paths += m * self.npix


@contextlib.contextmanager
def deferred_signals():
    """Hold SIGINT/SIGTERM while numba compiles or loads the kernels (an interrupt inside
    LLVM leaves a mess); a signal that came meanwhile is raised as KeyboardInterrupt after."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    got = []
    sigs = [signal.SIGINT, signal.SIGTERM]
    old = {s: signal.getsignal(s) for s in sigs}
    for s in sigs:
        signal.signal(s, lambda num, frame: got.append(num))
    try:
        yield
    finally:
        for s in sigs:
            signal.signal(s, old[s])
    if got:
        raise KeyboardInterrupt


def _batch_sizes(spp: int, batches: int) -> list[int]:
    b = min(batches, spp)
    return [spp // b + (1 if i < spp % b else 0) for i in range(b)]


def warm_kernels(scene: Scene) -> None:
    """Compile (first use) or load the kernels ``scene`` needs, with interrupts held."""
    methods = [m for m in ("path", "light") if m in set(scene.assignment.values())]
    with deferred_signals():
        for m in methods:
            _Pass(scene, m, 0).warm()
        if scene.integrator.type == "model":
            from scatterlib.render.integrators.model import warm

            warm(pack(scene))


def render(scene: Scene, spp: int | None = None, time: float | None = None, threads: int = 0,
           seed: int | None = None, progress: bool = False) -> Image:
    """Render ``scene``.

    Args:
        scene: a validated scene (:func:`scatterlib.render.load_scene`).
        spp: samples per pixel (default: the camera's ``spp``); ignored with ``time``.
        time: seconds to render for instead of a fixed spp (at least 2 batches are done).
        threads: numba threads, 0 = all cores; never changes a fixed-spp image.
        seed: random seed (default: the camera's ``seed``).
        progress: print progress lines on stderr.

    Returns:
        :class:`~scatterlib.render.film.Image` with ``image``, ``image_err`` (H, W, 3) and
        ``attrs``.

    Raises:
        ScatterlibError: bad spp, time or threads.
    """
    import numba

    spp = scene.camera.spp if spp is None else int(spp)
    seed = scene.camera.seed if seed is None else int(seed)
    if time is None and spp < 2:
        raise ScatterlibError(f"spp must be >= 2 (errors come from independent batches), got {spp}")
    if time is not None and not time > 0:
        raise ScatterlibError(f"time must be > 0 seconds, got {time}")
    if threads < 0:
        raise ScatterlibError(f"threads must be >= 0, got {threads}")
    numba.set_num_threads(threads or numba.config.NUMBA_NUM_THREADS)
    if scene.integrator.type == "model":
        return _render_model(scene, progress)
    methods = [m for m in ("path", "light") if m in set(scene.assignment.values())]
    passes = [_Pass(scene, m, seed) for m in methods]
    with deferred_signals():
        for ps in passes:
            ps.warm()
    W, H = scene.camera.resolution
    t_start = _time.perf_counter()
    last = [t_start]

    def report(done: int, total: int | None) -> None:
        now = _time.perf_counter()
        if not progress or (now - last[0] < 2.0 and done != total):
            return
        last[0] = now
        el = now - t_start
        left = (f", about {el / done * (total - done):.0f} s left" if total else
                f", {max(0.0, time - el):.0f} s left")
        print(f"render: {done} spp{'/' + str(total) if total else ''}, {el:.1f} s elapsed{left}",
              file=sys.stderr, flush=True)

    s0 = 0
    if time is None:
        for m in _batch_sizes(spp, scene.integrator.batches):
            for ps in passes:
                ps.run(s0, m)
            s0 += m
            report(s0, spp)
    else:
        m = 1
        target = max(time / 32.0, 0.05)
        while True:
            t0 = _time.perf_counter()
            for ps in passes:
                ps.run(s0, m)
            s0 += m
            now = _time.perf_counter()
            dt = max(now - t0, 1e-6)
            report(s0, None)
            nxt = int(min(4 * m, max(1, m * target / dt)))
            rounds = passes[0].film.batches
            if rounds >= 2 and now - t_start + dt * nxt / m > time:
                break
            m = nxt
    seconds = _time.perf_counter() - t_start
    image = sum(ps.film.mean() for ps in passes)
    err = np.sqrt(sum(ps.film.error() ** 2 for ps in passes))
    counts = sum(ps.counts for ps in passes)
    paths = sum(ps.paths for ps in passes)
    attrs = {
        "scene": scene.to_json(),
        "scene_file": scene.path,
        "spp": s0,
        "seed": seed,
        "batches": passes[0].film.batches,
        "seconds": seconds,
        "paths": paths,
        "paths_per_second": paths / seconds,
        "samples_per_second": s0 * W * H / seconds,
        "scattering_events": int(counts[L.K_SCATTER]),
        "ray_segments": int(counts[L.K_SEGMENTS]),
        "nonfinite_paths": int(counts[L.K_NONFINITE]),
        "truncated_paths": int(counts[L.K_TRUNCATED]),
        "integrators": json.dumps({str(k): v for k, v in sorted(scene.assignment.items())}),
        "time_limit": float(time) if time is not None else 0.0,
        "threads": int(numba.get_num_threads()),
        "software_version": __version__,
        "created": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
    }
    if progress and (attrs["nonfinite_paths"] or attrs["truncated_paths"]):
        print(f"render: warning: {attrs['nonfinite_paths']} non-finite and "
              f"{attrs['truncated_paths']} truncated paths were dropped", file=sys.stderr)
    return Image(image.reshape(H, W, 3), err.reshape(H, W, 3), attrs)


def _render_model(scene: Scene, progress: bool) -> Image:
    """The model integrator's image (deterministic: ``image_err`` is zero, spp and seed
    do not apply)."""
    import numba

    from scatterlib.render.integrators.model import render_model, warm

    pk = pack(scene)
    with deferred_signals():
        warm(pk)
    W, H = scene.camera.resolution
    say = (lambda msg: print(msg, file=sys.stderr, flush=True)) if progress else None
    t0 = _time.perf_counter()
    img = render_model(scene, pk, progress=say)
    seconds = _time.perf_counter() - t0
    n_rays = W * H * scene.integrator.samples ** 2
    attrs = {
        "scene": scene.to_json(), "scene_file": scene.path, "spp": scene.integrator.samples ** 2,
        "seed": 0, "batches": 0, "seconds": seconds, "paths": 0,
        "paths_per_second": 0.0, "samples_per_second": n_rays / seconds,
        "scattering_events": 0, "ray_segments": n_rays, "nonfinite_paths": 0,
        "truncated_paths": 0,
        "integrators": json.dumps({str(k): v for k, v in sorted(scene.assignment.items())}),
        "time_limit": 0.0, "threads": int(numba.get_num_threads()),
        "software_version": __version__,
        "created": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
    }
    if not np.all(np.isfinite(img)):
        raise ScatterlibError("the model integrator gave non-finite pixels (a camera ray "
                              "through the field's singular source point?)")
    return Image(img.reshape(H, W, 3), np.zeros((H, W, 3)), attrs)
