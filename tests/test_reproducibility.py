"""Same seed gives bitwise-identical tallies whatever the number of threads; distinct seeds
and chunks give different (independent) photons."""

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
