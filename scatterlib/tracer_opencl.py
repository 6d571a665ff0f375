"""OpenCL photon tracer (pyopencl; PoCL on the CPU or any OpenCL GPU with fp64).

The kernel, ``scatterlib/kernels/transport.cl``, is the mirror image of the numba tracer
(:mod:`scatterlib.tracer_numba`, :mod:`scatterlib.rng`, :mod:`scatterlib.phase`,
:mod:`scatterlib.frame`) in OpenCL C: the same functions under the same names, in the same
order (docs/opencl.md, "Function table"). This module picks the device, builds the kernel once
per process and device, and turns launches into batches.

Device: ``PYOPENCL_CTX`` (pyopencl's syntax, e.g. ``0:0`` = platform 0, device 0) when set,
otherwise the first device of the first platform that has one.

Precision and determinism: the kernel adds tally contributions as int64 fixed point,
``round(v * FIXED_SCALE)``, with atomic adds into one tally or, where the copies are small
(``PRIVATE_TALLY_BYTES``), plain adds into each work-item's own copy; integer addition is
associative, so a launch's sums are the same whatever the work-group size, global size,
copies or scheduling. With the order tallies on, the totals are formed in the fold as the
exact integer sums of their rest (uncollided light), once and multiply scattered bins
(:func:`fold_ranges`). Per-photon scalars
are written to a per-photon record and summed in photon order (kernel ``reduce_photons``, as
numba does). A batch is traced as launches of at most ``launch_photons`` photons (a function
of the photon numbers only); kernel ``fold`` adds each launch's integer sums to the batch's
float64 sums, in launch order (on a CPU device the batch sums live in host memory and are
mapped, not copied). Each photon also reports an upper bound of what it added to any
one bin; a launch whose total bound could overflow int64 raises a flag and its batch is traced
again on a host-checked path in launches halved until each fits, so overflow cannot pass
silently. Details and numbers: docs/opencl.md.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from scatterlib.errors import ScatterlibError
from scatterlib.kernel_params import (
    I_ORDERS, NSC, NTAL, PATH_LEN, R_MULTIPLE, R_SINGLE, T_FLUENCE, T_IRR2, T_MULTIPLE,
    T_SINGLE, n_radiance, n_radiance_blocks, n_space, n_spatial_rows, opencl_defines,
)

KERNEL_PATH = Path(__file__).with_name("kernels") / "transport.cl"
FIXED_SCALE = 2.0 ** 32          # tally units per unit weight (or weight x mfp)
# |sum of rounded contributions| <= 2 * bound * FIXED_SCALE must stay below 2^63
BOUND_LIMIT = 2.0 ** 62 / FIXED_SCALE
# per-photon record written by the kernel: NSC scalars, the overflow bound, the collisions
PH_BOUND, PH_EVENTS = NSC, NSC + 1
PH_LEN = NSC + 2
LAUNCH_PHOTONS = 1 << 18
# private tallies (one copy per work-item, plain adds) when all copies together fit in this
# many bytes on a CPU device; else one tally shared by all, atomic adds (docs/opencl.md,
# "Private tallies")
PRIVATE_TALLY_BYTES = 1 << 20
INSTALL_HINT = 'install PoCL, the CPU OpenCL driver: pip install "pyopencl[pocl]"'

# what a build failing with "unknown target CPU" needs (docs/opencl.md, "PyPI's PoCL and new CPUs")
UNKNOWN_CPU_HINT = ("the PoCL that comes with pyopencl does not know this CPU; install the "
                    "system's PoCL (Debian, Ubuntu: apt-get install pocl-opencl-icd), which "
                    "pyopencl then uses, or use --backend numba")

_PROGRAMS: dict = {}             # (device, record_path) -> (context, queue, program)


def _import_cl():
    try:
        import pyopencl as cl
    except ImportError as exc:
        raise ScatterlibError(f"the opencl backend needs pyopencl ({exc}); {INSTALL_HINT}") \
            from None
    return cl


def select_device():
    """The OpenCL device to use: ``PYOPENCL_CTX`` if set, else the first device found."""
    cl = _import_cl()
    spec = os.environ.get("PYOPENCL_CTX")
    if spec:
        try:
            return cl.create_some_context(interactive=False).devices[0]
        except Exception as exc:  # noqa: BLE001 - any failure: the selection is unusable
            msg = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            raise ScatterlibError(f"PYOPENCL_CTX={spec!r} selects no usable OpenCL device "
                                  f"({msg}); unset it to use the first device") from None
    try:
        platforms = cl.get_platforms()
    except Exception:  # noqa: BLE001 - no ICD loader or no platform
        platforms = []
    for platform in platforms:
        try:
            devices = platform.get_devices()
        except Exception:  # noqa: BLE001 - a platform without devices raises
            devices = []
        if devices:
            return devices[0]
    raise ScatterlibError(f"no OpenCL platform or device found; {INSTALL_HINT} "
                          "(or use --backend numba)")


def device_name(device) -> str:
    return f"{device.platform.name.strip()}: {device.name.strip()} (OpenCL)"


def pocl_cpu(device) -> bool:
    cl = _import_cl()
    return "Portable Computing Language" in device.platform.name and \
        bool(device.type & cl.device_type.CPU)


def _aligned_zeros(n: int, align: int = 4096) -> np.ndarray:
    """float64 zeros whose data starts on an ``align``-byte boundary (a USE_HOST_PTR buffer
    that the device can use in place)."""
    raw = np.zeros(8 * n + align, np.uint8)
    offset = (-raw.ctypes.data) % align
    return raw[offset:offset + 8 * n].view(np.float64)


def fold_ranges(ipar: np.ndarray) -> tuple[list[tuple[int, int]],
                                           list[tuple[int, int, int, int]]]:
    """How the kernels fold a launch's tally (spatial rows, then radiance blocks).

    Returns:
        (alone, totals): ``alone``, the (start, stop) ranges of flat bins that fold by
        themselves (kernel ``fold``); ``totals``, with the order tallies on, the (start, stop,
        o1, o2) ranges of the totals' bins (rows T_FLUENCE .. T_IRR2, radiance block 0) that
        kernel ``fold_orders`` folds together with their once and multiply scattered bins o1
        and o2 further, the total being the sum of the three (the kernel's total_add). Every
        bin is folded exactly once.
    """
    ns = n_space(ipar)
    n_spatial = n_spatial_rows(ipar) * ns
    nr = n_radiance(ipar)
    n_tally = n_spatial + n_radiance_blocks(ipar) * nr
    if ipar[I_ORDERS] == 0:
        return [(0, n_tally)], []
    # the totals' rows are T_FLUENCE .. T_IRR2, their orders' rows T_SINGLE + the same and
    # T_MULTIPLE + the same; rows between and after fold alone
    n_q = T_IRR2 + 1 - T_FLUENCE
    totals = [(T_FLUENCE * ns, (T_IRR2 + 1) * ns, (T_SINGLE - T_FLUENCE) * ns,
               (T_MULTIPLE - T_FLUENCE) * ns)]
    if nr:
        totals.append((n_spatial, n_spatial + nr, R_SINGLE * nr, R_MULTIPLE * nr))
    taken = sorted([(T_FLUENCE, T_IRR2 + 1), (T_SINGLE, T_SINGLE + n_q),
                    (T_MULTIPLE, T_MULTIPLE + n_q)])
    alone, row = [], 0
    for lo, hi in taken + [(n_spatial_rows(ipar), None)]:
        if lo > row:
            alone.append((row * ns, lo * ns))
        row = hi
    return alone, totals


def kernel_source(record_path: int = 0, libm_log: bool = False) -> str:
    """The kernel source as built: generated defines, then transport.cl."""
    defs = [("FIXED_SCALE", repr(FIXED_SCALE)), ("PH_BOUND", PH_BOUND),
            ("PH_EVENTS", PH_EVENTS), ("PH_LEN", PH_LEN), ("RECORD_PATH", int(record_path))]
    if libm_log:
        defs.append(("FREE_PATH_LOG", "__builtin_log"))
    head = opencl_defines() + "".join(f"#define {k} {v}\n" for k, v in defs)
    return head + KERNEL_PATH.read_text()


def _program(device, record_path: int):
    key = (device.int_ptr, record_path)
    if key not in _PROGRAMS:
        cl = _import_cl()
        missing = [e for e in ("cl_khr_fp64", "cl_khr_int64_base_atomics")
                   if e not in device.extensions.split()]
        if missing:
            raise ScatterlibError(f"OpenCL device {device_name(device)} lacks "
                                  f"{', '.join(missing)}; choose another with PYOPENCL_CTX "
                                  "or use --backend numba")
        ctx = cl.Context([device])
        queue = cl.CommandQueue(ctx)
        prg = None
        if pocl_cpu(device):  # the C library's log; fall back to OpenCL's if it fails
            # Only a failed build, launch or smoke result falls back: a Python error in the
            # smoke test itself must surface, or every run silently gets OpenCL's log
            # (paths then differ from numba's by an ulp).
            try:
                prg = cl.Program(ctx, kernel_source(record_path, True)).build()
                _smoke_test(ctx, queue, prg)
            except (cl.Error, SmokeTestFailed):
                prg = None
        if prg is None:
            try:
                prg = cl.Program(ctx, kernel_source(record_path)).build()
            except cl.RuntimeError as exc:
                raise ScatterlibError(build_failure(device, str(exc))) from None
        _PROGRAMS[key] = (ctx, queue, prg)
    return _PROGRAMS[key]


def build_failure(device, log: str) -> str:
    """The one-line message of a failed kernel build: the compiler's last error line (else the
    log's last line) and, where PoCL does not know the CPU, what to install."""
    lines = [ln.strip() for ln in log.strip().splitlines() if ln.strip()]
    errors = [ln for ln in lines if "error" in ln.lower() and "clBuildProgram" not in ln]
    msg = f"OpenCL kernel build failed on {device_name(device)}: {(errors or lines or ['?'])[-1]}"
    if "unknown target CPU" in log:
        msg += f" ({UNKNOWN_CPU_HINT})"
    return msg


class SmokeTestFailed(RuntimeError):
    """The C-library-log build ran one photon and got a wrong result."""


def _smoke_test(ctx, queue, prg) -> None:
    """Trace one photon (albedo 0, one-bin point scene): the build links and runs sanely."""
    cl = _import_cl()
    from scatterlib.kernel_params import (
        I_N1, I_N2, I_NPH, I_NTH, I_SCENE, NIPAR, NPAR, P_ALB, P_CUT2, P_D1, P_D2, P_MAX1,
        P_RSURV, P_RTHR, SC_ABS, SC_R2, SCENE_POINT,
    )
    par, ipar = np.zeros(NPAR), np.zeros(NIPAR, dtype=np.int64)
    par[[P_ALB, P_CUT2, P_RTHR, P_RSURV, P_MAX1, P_D1, P_D2]] = 0.0, 1e6, 1e-2, 0.1, 1.0, 1.0, 1.0
    ipar[[I_SCENE, I_N1, I_N2, I_NTH, I_NPH]] = SCENE_POINT, 1, 1, 1, 1
    mf = cl.mem_flags
    bufs = [cl.Buffer(ctx, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=a) for a in (par, ipar)]
    tally = cl.Buffer(ctx, mf.READ_WRITE | mf.COPY_HOST_PTR,
                      hostbuf=np.zeros(NTAL + 1, np.int64))
    phot = np.zeros(PH_LEN)
    pbuf = cl.Buffer(ctx, mf.READ_WRITE, phot.nbytes)
    scratch = cl.Buffer(ctx, mf.READ_WRITE, 64)
    prg.transport(queue, (1,), (1,), np.uint64(12345), np.int64(0), np.int64(1), *bufs, tally,
                  pbuf, scratch, np.int64(0))  # (paths: unused; the shared tally)
    cl.enqueue_copy(queue, phot, pbuf)
    queue.finish()
    if not (phot[SC_ABS] == 1.0 and phot[PH_EVENTS] == 1 and 0 < phot[SC_R2] < 1e3):
        raise SmokeTestFailed("smoke test failed")


class OpenCLBackend:
    """Runs each batch as one or more kernel launches on one OpenCL device.

    ``local_size`` (work-group size), ``global_size`` (work-items of a launch; each loops
    over photons) and ``private_tally`` (True: each work-item adds into its own copy of the
    tally, False: all into one with atomics; None: private on a CPU device when the copies
    fit in ``PRIVATE_TALLY_BYTES``) and ``zero_copy`` (True: the batch tallies live in host
    memory, mapped; False: copied from the device; None: zero copy on a CPU device) change
    the speed, never the result.
    """

    name = "opencl"

    def __init__(self, par: np.ndarray, ipar: np.ndarray, local_size: int | None = None,
                 global_size: int | None = None, launch_photons: int = LAUNCH_PHOTONS,
                 record_path: int = 0, private_tally: bool | None = None,
                 zero_copy: bool | None = None):
        cl = self.cl = _import_cl()
        self.device = select_device()
        self.ctx, self.queue, prg = _program(self.device, record_path)
        self.kernel = cl.Kernel(prg, "transport")
        self.fold = cl.Kernel(prg, "fold")
        self.fold_orders = cl.Kernel(prg, "fold_orders")
        self.sum_copies = cl.Kernel(prg, "sum_copies")
        self.fold_alone, self.fold_totals = fold_ranges(ipar)
        cpu = bool(self.device.type & cl.device_type.CPU)
        cu = self.device.max_compute_units
        self.local_size = int(local_size or (1 if cpu else 64))
        self.global_size = int(global_size or (cu * (8 if cpu else 2048)))
        self.launch_photons = int(launch_photons)
        self.record_path = int(record_path)
        self.n_space = n_space(ipar)
        self.n_rows = n_spatial_rows(ipar)
        self.n_rad = n_radiance_blocks(ipar) * n_radiance(ipar)
        self.n_tally = self.n_rows * self.n_space + self.n_rad  # spatial rows, then radiance
        # private tallies: one per work-item of a full launch, 64-byte aligned (no false
        # sharing between neighbours); shared: one copy (stride 0 tells the kernel)
        work_items = self._global(self.global_size)
        stride = -(-self.n_tally // 8) * 8
        if private_tally is None:
            private_tally = cpu and work_items * stride * 8 <= PRIVATE_TALLY_BYTES
        self.n_copies = work_items if private_tally else 1
        self.copy_stride = stride if private_tally else 0
        mf = cl.mem_flags
        self.par_buf = cl.Buffer(self.ctx, mf.READ_ONLY | mf.COPY_HOST_PTR,
                                 hostbuf=np.ascontiguousarray(par, dtype=np.float64))
        self.ipar_buf = cl.Buffer(self.ctx, mf.READ_ONLY | mf.COPY_HOST_PTR,
                                  hostbuf=np.ascontiguousarray(ipar, dtype=np.int64))
        # the launch's int64 fixed-point tally (spatial rows, then radiance), or its copies
        self.fixed_bytes = 8 * (self.n_copies * stride if private_tally else self.n_tally)
        self.fixed_tally_buf = cl.Buffer(self.ctx, mf.READ_WRITE, self.fixed_bytes)
        self._clear()
        # two slots, so that batch b + 1 runs on the device while the caller takes batch b:
        # float64 batch tally, batch scalars (NSC sums, NSC squares, collisions), overflow flag.
        # On a CPU device the batch tally lives in host memory (USE_HOST_PTR: the fold writes
        # it in place, and mapping it is free), else it is copied after each batch.
        self.zero_copy = cpu if zero_copy is None else bool(zero_copy)
        self.slots, self._maps = [], [None, None]
        for _ in range(2):
            tally, scalars = _aligned_zeros(self.n_tally), np.zeros(2 * NSC + 1)
            flag = np.zeros(1, np.int32)
            tally_buf = (cl.Buffer(self.ctx, mf.READ_WRITE | mf.USE_HOST_PTR, hostbuf=tally)
                         if self.zero_copy else cl.Buffer(self.ctx, mf.READ_WRITE, tally.nbytes))
            self.slots.append((tally, scalars, flag, tally_buf,
                               cl.Buffer(self.ctx, mf.READ_WRITE, scalars.nbytes),
                               cl.Buffer(self.ctx, mf.READ_WRITE, flag.nbytes)))
        self.reduce = cl.Kernel(prg, "reduce_photons")
        self.photon_records = np.zeros((self.launch_photons, PH_LEN))
        self.photon_records_buf = cl.Buffer(self.ctx, mf.READ_WRITE, self.photon_records.nbytes)
        self.no_paths_buf = cl.Buffer(self.ctx, mf.READ_WRITE, 8)  # RECORD_PATH = 0

    def attrs(self) -> dict:
        return {"device": device_name(self.device)}

    def _global(self, n: int) -> int:
        g = min(self.global_size, n)
        return -(-g // self.local_size) * self.local_size

    def _clear(self) -> None:
        self.cl.enqueue_fill_buffer(self.queue, self.fixed_tally_buf, np.int64(0), 0,
                                    self.fixed_bytes)

    def _transport(self, key, first: int, n: int, paths_buf=None) -> None:
        """Enqueue the tracing of photons first .. first+n-1 into the fixed-point buffer."""
        self.kernel.set_args(np.uint64(key), np.int64(first), np.int64(n), self.par_buf,
                             self.ipar_buf, self.fixed_tally_buf, self.photon_records_buf,
                             paths_buf or self.no_paths_buf, np.int64(self.copy_stride))
        self.cl.enqueue_nd_range_kernel(self.queue, self.kernel, (self._global(n),),
                                        (self.local_size,))

    def _fold(self, tally_buf, first_launch: bool) -> None:
        """Enqueue the fold of the launch's tally (private: of the sum of its copies) into
        ``tally_buf``, clearing it."""
        q, fixed, first = self.queue, self.fixed_tally_buf, np.int32(first_launch)
        if self.n_copies > 1:
            self.sum_copies(q, (self.n_tally,), None, fixed, np.int64(self.n_copies),
                            np.int64(self.copy_stride))
        for start, stop in self.fold_alone:
            self.fold(q, (stop - start,), None, fixed, tally_buf, first,
                      global_offset=(start,))
        for start, stop, o1, o2 in self.fold_totals:
            self.fold_orders(q, (stop - start,), None, fixed, tally_buf, first, np.int64(o1),
                             np.int64(o2), global_offset=(start,))

    def _take_tally(self, i: int, blocking: bool = False) -> None:
        """Enqueue the hand-over of slot i's batch tally to the host: map it (zero copy) or
        copy it into the slot's array."""
        tally, tally_buf = self.slots[i][0], self.slots[i][3]
        if self.zero_copy:  # the mapped pointer is the host array itself (USE_HOST_PTR)
            self._maps[i], _ = self.cl.enqueue_map_buffer(
                self.queue, tally_buf, self.cl.map_flags.READ | self.cl.map_flags.WRITE, 0,
                tally.shape, tally.dtype,
                is_blocking=blocking)
        else:
            self.cl.enqueue_copy(self.queue, tally, tally_buf, is_blocking=blocking)

    def _release_tally(self, i: int) -> None:
        """Give slot i's batch tally back to the device (unmap) before kernels write it."""
        if self._maps[i] is not None:
            self._maps[i].base.release(self.queue)
            self._maps[i] = None

    def _submit(self, key, first: int, count: int, i: int) -> object:
        """Enqueue a whole batch into slot i (launches, reductions, folds, hand-over of the
        tally, copies); returns the last event."""
        self._release_tally(i)
        tally, scalars, flag, tally_buf, scalars_buf, flag_buf = self.slots[i]
        for f in range(first, first + count, self.launch_photons):
            m = min(self.launch_photons, first + count - f)
            self._transport(key, f, m)
            self.reduce(self.queue, (1,), (1,), self.photon_records_buf, np.int64(m),
                        scalars_buf, np.int32(f == first), np.float64(BOUND_LIMIT), flag_buf)
            self._fold(tally_buf, f == first)
        cl, q = self.cl, self.queue
        self._take_tally(i)
        cl.enqueue_copy(q, scalars, scalars_buf, is_blocking=False)
        return cl.enqueue_copy(q, flag, flag_buf, is_blocking=False)

    def _trace_checked(self, key, first: int, n: int, tally_buf, scalar_sums,
                       first_launch: bool):
        """Safe path: photons first .. first+n-1 checked launch by launch on the host, split
        in halves while the overflow bound is too large; returns (collisions, first_launch)."""
        cl, q = self.cl, self.queue
        self._transport(key, first, n)
        records = self.photon_records[:n]
        cl.enqueue_copy(q, records, self.photon_records_buf)
        if records[:, PH_BOUND].sum() >= BOUND_LIMIT:  # an int64 tally could overflow
            self._clear()
            if n == 1:
                raise ScatterlibError(f"photon {first} scored more than {BOUND_LIMIT:.3g} "
                                      "into the fixed-point tally; use --backend numba")
            h = n // 2
            e1, first_launch = self._trace_checked(key, first, h, tally_buf, scalar_sums,
                                                   first_launch)
            e2, first_launch = self._trace_checked(key, first + h, n - h, tally_buf,
                                                   scalar_sums, first_launch)
            return e1 + e2, first_launch
        self._fold(tally_buf, first_launch)
        for r in records[:, :NSC]:  # photon order, as the reduction kernel
            scalar_sums[0] += r
            scalar_sums[1] += r * r
        return int(records[:, PH_EVENTS].astype(np.int64).sum()), False

    def _retrace(self, key, first: int, count: int, i: int):
        """Trace a batch again on the safe path (after its overflow flag was raised) into
        slot i."""
        self.queue.finish()
        self._release_tally(i)
        tally, scalars, flag, tally_buf, scalars_buf, flag_buf = self.slots[i]
        scalar_sums = np.zeros((2, NSC))
        events, first_launch = 0, True
        for f in range(first, first + count, self.launch_photons):
            m = min(self.launch_photons, first + count - f)
            e, first_launch = self._trace_checked(key, f, m, tally_buf, scalar_sums,
                                                  first_launch)
            events += e
        self._take_tally(i, blocking=True)
        scalars[:NSC], scalars[NSC:2 * NSC], scalars[2 * NSC] = (scalar_sums[0], scalar_sums[1],
                                                                  events)

    def run(self, key, starts: np.ndarray, counts: np.ndarray):
        """Yield (spatial_tally, radiance_tally, scalar_sums, events) of each batch, in order
        (views, valid until the next).

        Batch b + 1 is enqueued before batch b is handed over, so the device works while the
        caller accumulates.
        """
        ns = self.n_rows * self.n_space
        pending = None
        for b in range(len(starts) + 1):
            if b < len(starts):
                i = b % 2
                slot = self.slots[i]
                if counts[b] > 0:
                    done = self._submit(key, int(starts[b]), int(counts[b]), i)
                else:  # the host writes the (mapped) slot
                    self._release_tally(i)
                    self._take_tally(i, blocking=True)
                    slot[0][:], slot[1][:], slot[2][:], done = 0.0, 0.0, 0, None
                nxt = (b, i, done)
            if pending is not None:
                pb, pi, done = pending
                tally, scalars, flag = self.slots[pi][:3]
                if done is not None:
                    done.wait()
                if flag[0]:
                    self._retrace(key, int(starts[pb]), int(counts[pb]), pi)
                scalar_sums = np.stack([scalars[:NSC], scalars[NSC:2 * NSC]])
                yield (tally[:ns].reshape(self.n_rows, self.n_space), tally[ns:], scalar_sums,
                       int(scalars[2 * NSC]))
            pending = nxt if b < len(starts) else None

    def trace_paths(self, key, first: int, n: int):
        """(paths, photon_scalars, events) of photons first .. first + n - 1 (tests), as
        :meth:`scatterlib.tracer_numba.NumbaBackend.trace_paths` returns them.

        paths: (n, record_path, PATH_LEN), the first collisions (kernel_params.PATH_*
        columns), NaN rows after a photon's last collision; photon_scalars: (n, NSC);
        events: (n,) collisions. Needs ``record_path > 0``.
        """
        assert 0 < self.record_path and n <= self.launch_photons
        cl = self.cl
        paths = np.full((n, self.record_path, PATH_LEN), np.nan)
        paths_buf = cl.Buffer(self.ctx, cl.mem_flags.READ_WRITE | cl.mem_flags.COPY_HOST_PTR,
                              hostbuf=paths)
        self._transport(key, first, n, paths_buf)
        self._clear()
        cl.enqueue_copy(self.queue, paths, paths_buf)
        records = self.photon_records[:n]
        cl.enqueue_copy(self.queue, records, self.photon_records_buf)
        self.queue.finish()
        return paths, records[:, :NSC].copy(), records[:, PH_EVENTS].astype(np.int64)
