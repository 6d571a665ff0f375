"""Same seed gives bitwise-identical tallies whatever the number of threads or slices;
distinct seeds and chunks give different (independent) photons; recording a photon's path
(numba) does not change it."""

import numpy as np
import pytest

from scatterlib.config import make_config
from scatterlib.simulate import run_simulation

KW = dict(g=0.9, albedo=0.9, photons=20_000, seed=42, batches=8)


@pytest.mark.parametrize("scene,estimator", [("pencil", "collision"), ("point", "track-length")])
def test_threads_do_not_change_result(scene, estimator):
    one = run_simulation(make_config(scene=scene, threads=1, estimator=estimator, **KW))
    two = run_simulation(make_config(scene=scene, threads=2, estimator=estimator, **KW))
    for name, t in one.tallies.items():
        assert np.array_equal(t.values, two.tallies[name].values), name
        assert np.array_equal(t.errors, two.tallies[name].errors), name
    for key in ("absorbed", "mean_r2", "mean_z", "events"):
        assert one.attrs[key] == two.attrs[key]


def test_seeds_and_chunks_differ():
    base = run_simulation(make_config(scene="point", **KW))
    for change in ({"seed": 43}, {"chunk": 1}):
        other = run_simulation(make_config(scene="point", **{**KW, **change}))
        assert not np.array_equal(base.tallies["fluence"].values,
                                  other.tallies["fluence"].values)
        assert base.attrs["mean_r2"] != other.attrs["mean_r2"]


def test_slicing_batches_does_not_change_result(monkeypatch):
    """The numba backend traces a batch in slices (so an interrupt is answered quickly);
    photons keep their order in the batch buffer, so the result is bitwise the same."""
    import scatterlib.tracer_numba as tn

    cfg = make_config(scene="pencil", **KW)
    whole = run_simulation(cfg)
    monkeypatch.setattr(tn, "SLICE", 97)
    sliced = run_simulation(cfg)
    for name, t in whole.tallies.items():
        assert np.array_equal(t.values, sliced.tallies[name].values), name
    assert whole.attrs["events"] == sliced.attrs["events"]
    assert whole.attrs["mean_r2"] == sliced.attrs["mean_r2"]


def test_numba_path_recording_leaves_the_photons_unchanged():
    """Path recording (tests/statistical/test_opencl.py compares the backends' recorded paths) changes no
    photon: the collisions and scalars of recorded photons sum to those of the same photons
    traced as a batch without recording (the batch sums photons in the same order)."""
    from scatterlib.kernel_params import build_params
    from scatterlib.rng import run_key
    from scatterlib.tracer_numba import NumbaBackend

    cfg = make_config(scene="pencil", g=0.8, albedo=0.9, seed=3)
    par, ipar = build_params(cfg)
    key = np.uint64(run_key(cfg.seed, cfg.chunk))
    be = NumbaBackend(par, ipar, threads=1, record_path=5)
    _, scalars, events = be.trace_paths(key, 40, 30)
    tal, rad, sums, ev = next(be.run(key, np.array([40]), np.array([30])))
    assert events.sum() == ev and (events > 5).any()
    acc = np.zeros_like(sums)
    for r in scalars:  # photon order, as trace_batches sums them: bitwise equal
        acc[0] += r
        acc[1] += r * r
    assert acc.tobytes() == sums.tobytes()
