"""Readers for scene-file fields: each failure is one line naming the file and the field.

Every reader takes the mapping, the key and the dotted location of the mapping (``where``,
e.g. ``shapes[0]``) and raises :class:`SceneError` with ``<where>.<key>: <problem>``; the
scene loader prefixes the file name.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from scatterlib.errors import ScatterlibError


class SceneError(ScatterlibError):
    """A bad scene: ``<where>: <problem>`` (the loader adds the file name)."""


def loc(where: str, key: str | int | None = None) -> str:
    if key is None:
        return where
    if isinstance(key, int):
        return f"{where}[{key}]"
    return f"{where}.{key}" if where else key


def check_keys(d: dict, allowed, where: str) -> None:
    """Reject keys outside ``allowed`` (one line naming the first unknown key)."""
    for k in d:
        if k not in allowed:
            known = ", ".join(sorted(allowed))
            raise SceneError(f"{loc(where, str(k))}: unknown key; known: {known}")


def mapping(d: Any, where: str) -> dict:
    if not isinstance(d, dict):
        raise SceneError(f"{where}: must be a mapping of keys to values, got {_show(d)}")
    return d


def _show(v: Any) -> str:
    s = repr(v)
    return s if len(s) <= 40 else s[:37] + "..."


def required(d: dict, key: str, where: str) -> Any:
    if key not in d or d[key] is None:
        raise SceneError(f"{loc(where, key)}: missing (required)")
    return d[key]


def number(d: dict, key: str, where: str, default: Any = None, *, minimum: float | None = None,
           maximum: float | None = None, open_min: bool = False, open_max: bool = False) -> float:
    """A finite float within [minimum, maximum] (open ends on request)."""
    v = d.get(key, default)
    if v is None:
        raise SceneError(f"{loc(where, key)}: missing (required)")
    return check_number(v, loc(where, key), minimum, maximum, open_min, open_max)


def check_number(v: Any, where: str, minimum=None, maximum=None, open_min=False,
                 open_max=False) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise SceneError(f"{where}: must be a number, got {_show(v)}")
    x = float(v)
    if not math.isfinite(x):
        raise SceneError(f"{where}: must be finite, got {v}")
    if minimum is not None and (x < minimum or (open_min and x == minimum)):
        if minimum == 0 and x < 0:
            raise SceneError(f"{where}: negative value {v}; must be {'>' if open_min else '>='} 0")
        raise SceneError(f"{where}: must be {'>' if open_min else '>='} {_fmt(minimum)}, got {v}")
    if maximum is not None and (x > maximum or (open_max and x == maximum)):
        rel = "<" if open_max else "<="
        raise SceneError(f"{where}: must be {rel} {_fmt(maximum)}, got {v}")
    return x


def _fmt(x: float) -> str:
    return str(int(x)) if float(x).is_integer() else str(x)


def integer(d: dict, key: str, where: str, default: Any = None, *, minimum: int | None = None) -> int:
    v = d.get(key, default)
    if v is None:
        raise SceneError(f"{loc(where, key)}: missing (required)")
    if isinstance(v, float) and v.is_integer():
        v = int(v)
    if isinstance(v, bool) or not isinstance(v, int):
        raise SceneError(f"{loc(where, key)}: must be an integer, got {_show(v)}")
    if minimum is not None and v < minimum:
        raise SceneError(f"{loc(where, key)}: must be >= {minimum}, got {v}")
    return int(v)


def vector(d: dict, key: str, where: str, default: Any = None, *, n: int = 3,
           nonzero: bool = False) -> np.ndarray:
    """A list of ``n`` finite numbers (a direction when ``nonzero``: returned normalised)."""
    v = d.get(key, default)
    w = loc(where, key)
    if v is None:
        raise SceneError(f"{w}: missing (required)")
    if not isinstance(v, (list, tuple)) or len(v) != n:
        raise SceneError(f"{w}: must be a list of {n} numbers, got {_show(v)}")
    out = np.array([check_number(x, f"{w}[{i}]") for i, x in enumerate(v)], dtype=float)
    if nonzero:
        norm = float(np.linalg.norm(out))
        if norm == 0.0:
            raise SceneError(f"{w}: must not be the zero vector")
        out = out / norm
    return out


def rgb(d: dict, key: str, where: str, default: Any = None, *, minimum: float | None = 0.0,
        maximum: float | None = None, open_max: bool = False) -> np.ndarray:
    """A scalar (broadcast to the three channels) or [r, g, b], each within the bounds."""
    v = d.get(key, default)
    w = loc(where, key)
    if v is None:
        raise SceneError(f"{w}: missing (required)")
    if isinstance(v, (list, tuple)):
        if len(v) != 3:
            raise SceneError(f"{w}: must be a number or a list [r, g, b], got {_show(v)}")
        vals = [check_number(x, f"{w}[{i}]", minimum, maximum, False, open_max)
                for i, x in enumerate(v)]
    else:
        vals = [check_number(v, w, minimum, maximum, False, open_max)] * 3
    return np.array(vals, dtype=float)


def choice(d: dict, key: str, where: str, options, default: Any = None, what: str = "value") -> str:
    v = d.get(key, default)
    if v is None:
        raise SceneError(f"{loc(where, key)}: missing (required)")
    if not isinstance(v, str) or v not in options:
        raise SceneError(f"{loc(where, key)}: unknown {what} {_show(v)}; known: "
                         f"{', '.join(sorted(options))}")
    return v
