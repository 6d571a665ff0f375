"""The paired A/B timing loop of the benchmarks/ab_*.py and fom_estimators.py scripts.

On a shared machine two runs minutes apart see different loads, so these scripts run the
sides they compare in one process, one call of each per round, the order swapped every
round, and compare run r of one side with run r of the other.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable, Mapping
from typing import Any


class Disagree(Exception):
    """Raised by a ``check`` of :func:`run_paired` when the sides' results differ."""


def events_per_second(result, cpu_s: float, wall_s: float) -> tuple[float, float]:
    """(CPU, wall) rates in millions per second of a result whose first item counts events."""
    return result[0] / cpu_s / 1e6, result[0] / wall_s / 1e6


def run_paired(runs: Mapping[str, Callable[[int], Any]], rounds: int, *,
               rate: Callable[[Any, float, float], tuple[float, float]] = events_per_second,
               check: Callable[[int, dict[str, Any]], None] | None = None,
               each: Callable[[int, str, Any, float, float], None] | None = None,
               ) -> tuple[dict[str, list[float]], dict[str, list[float]]]:
    """Call the named sides ``rounds`` times each, in the order of ``runs`` in even rounds
    and in reverse order in odd ones.

    Args:
        runs: side name -> callable, called with the round number (0, 1, ...).
        rounds: how many rounds.
        rate: (result, CPU seconds of the process, wall seconds) of one call -> its (CPU,
            wall) rate; default :func:`events_per_second`.
        check: called after each round with the round number and {side: result}; it raises
            :class:`Disagree` to stop.
        each: called after each call with (round, side, result, cpu rate, wall rate).

    Returns:
        ({side: CPU rates}, {side: wall rates}), one rate per round.

    Raises:
        Disagree: from ``check``.
    """
    cpu: dict[str, list[float]] = {side: [] for side in runs}
    wall: dict[str, list[float]] = {side: [] for side in runs}
    order = list(runs.items())
    for r in range(rounds):
        results = {}
        for side, run in (order if r % 2 == 0 else order[::-1]):
            c0, w0 = time.process_time(), time.perf_counter()
            results[side] = run(r)
            c1, w1 = time.process_time(), time.perf_counter()
            rc, rw = rate(results[side], c1 - c0, w1 - w0)
            cpu[side].append(rc)
            wall[side].append(rw)
            if each is not None:
                each(r, side, results[side], rc, rw)
        if check is not None:
            check(r, results)
    return cpu, wall


def ratios(a: list[float], b: list[float]) -> list[float]:
    """The paired ratios b[r] / a[r]."""
    return [y / x for x, y in zip(a, b)]


def spread(values: list[float], fmt: str = ".3f", width: int = 0) -> str:
    """``"median [min, max]"`` of ``values``, the median ``width`` wide, all in ``fmt``."""
    med = f"{statistics.median(values):{width or ''}{fmt}}"
    return f"{med} [{min(values):{fmt}}, {max(values):{fmt}}]"


def best_median(values: list[float]) -> str:
    """``"best B median M"`` of rates (the largest and the median), 6.2f each."""
    return f"best {max(values):6.2f} median {statistics.median(values):6.2f}"
