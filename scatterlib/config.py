"""Simulation configuration: one dataclass, validated once, shared by every backend.

A configuration comes from defaults, then an optional YAML file, then command-line
options (later wins). :func:`make_config` validates everything and raises
:class:`~scatterlib.errors.ScatterlibError` with a message naming the bad key.
The resolved configuration is stored as JSON in every output file (``config``).
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from scatterlib.errors import ScatterlibError
from scatterlib.grid import PHI_LAYOUTS

SCENES = ("pencil", "point")
BACKENDS = ("numba", "opencl")
ESTIMATORS = ("collision", "track-length")
WEIGHTINGS = ("implicit", "analog")
MAX_ORDER_SPLIT = 100  # order_split: rows of the fluence by scattering order

# Default tally grids (lengths in mean free paths). Pencil: the master's report's
# rho in [0, 1.5], z in [-1, 3]; phi bins centred on phi = 0 (scatterlib.grid.phi_edges);
# point: shells up to 10 mfp.
DEFAULT_GRIDS: dict[str, dict[str, float | int | str]] = {
    "pencil": {
        "rho_max": 1.5, "n_rho": 15,
        "z_min": -1.0, "z_max": 3.0, "n_z": 40,
        "n_theta": 36, "n_phi": 36, "phi_edges": "centred",
    },
    "point": {"r_max": 10.0, "n_r": 50},
}


@dataclass
class SimConfig:
    """Everything that defines one simulation (see README, "Configuration")."""

    scene: str = "pencil"          # pencil (collimated beam along +z) or point (isotropic)
    g: float = 0.9                 # Henyey-Greenstein anisotropy, |g| < 1
    albedo: float = 0.99           # single-scattering albedo sigma_s/sigma_t in [0, 1]
    photons: int = 1_000_000       # number of source photons
    seed: int = 1                  # random seed (non-negative integer)
    chunk: int = 0                 # stream index: same seed, other chunk = independent photons
    backend: str = "numba"         # numba (CPU threads) or opencl (PoCL / GPU)
    estimator: str = "collision"   # fluence estimator: collision or track-length
    weighting: str = "implicit"    # implicit capture + Russian roulette, or analog absorption
    batches: int = 32              # independent batches behind the per-bin standard errors
    threads: int = 0               # numba threads (0: all cores); never changes the result
    cutoff_radius: float = 500.0   # photons crossing this sphere (mfp) are recorded as escaped
    roulette_threshold: float = 1e-2   # implicit capture: roulette when weight drops below
    roulette_survival: float = 0.1     # survival probability of the roulette
    include_uncollided: bool = False   # pencil: put the uncollided beam into `radiance`
    orders: bool | None = None     # once/multiply scattered tallies (None: on for pencil only)
    order_split: int = 0           # K > 1: fluence by scattering order 1, ..., K-1, >= K
    grid: dict[str, Any] = field(default_factory=dict)  # tally grid, see DEFAULT_GRIDS

    def to_json(self) -> str:
        return json.dumps(dataclasses.asdict(self), sort_keys=True)


FIELDS = {f.name: f for f in dataclasses.fields(SimConfig)}


def _fail(key: str, msg: str) -> None:
    raise ScatterlibError(f"invalid {key}: {msg}")


def _as_number(key: str, value: Any, kind: type) -> Any:
    if isinstance(value, bool):
        _fail(key, f"expected a number, got {value!r}")
    if kind is int:
        try:
            f = float(value)  # accept "1e6"
        except (TypeError, ValueError):
            _fail(key, f"expected an integer, got {value!r}")
        if not math.isfinite(f) or f != int(f):
            _fail(key, f"expected an integer, got {value!r}")
        return int(f)
    try:
        f = float(value)
    except (TypeError, ValueError):
        _fail(key, f"expected a number, got {value!r}")
    if not math.isfinite(f):
        _fail(key, f"must be finite, got {value!r}")
    return f


def _as_bool(key: str, value: Any) -> bool:
    if isinstance(value, bool):
        return value
    if isinstance(value, str) and value.lower() in ("true", "yes", "1", "false", "no", "0"):
        return value.lower() in ("true", "yes", "1")
    _fail(key, f"expected true or false, got {value!r}")
    return False


def _choice(key: str, value: Any, choices: tuple[str, ...]) -> str:
    if value not in choices:
        _fail(key, f"unknown value {value!r} (choose from {', '.join(choices)})")
    return value


def _check_grid(scene: str, grid: dict[str, Any]) -> dict[str, Any]:
    defaults = DEFAULT_GRIDS[scene]
    unknown = sorted(set(grid) - set(defaults))
    if unknown:
        _fail(f"grid.{unknown[0]}",
              f"not a {scene} grid setting (known: {', '.join(defaults)})")
    out: dict[str, Any] = {}
    for key, default in defaults.items():
        if isinstance(default, str):  # the phi edges' layout
            out[key] = _choice(f"grid.{key}", grid.get(key, default), PHI_LAYOUTS)
            continue
        kind = int if isinstance(default, int) else float
        value = _as_number(f"grid.{key}", grid.get(key, default), kind)
        if key.startswith("n_") and not 1 <= value <= 100_000:
            _fail(f"grid.{key}", f"bin count must be between 1 and 100000, got {value}")
        out[key] = value
    if scene == "pencil":
        if out["rho_max"] <= 0:
            _fail("grid.rho_max", f"must be > 0, got {out['rho_max']}")
        if out["z_max"] <= out["z_min"]:
            _fail("grid.z_max", f"must exceed grid.z_min ({out['z_min']}), got {out['z_max']}")
        nrad = out["n_rho"] * out["n_z"] * out["n_theta"] * out["n_phi"]
        if nrad > 50_000_000:
            _fail("grid", f"radiance tally of {nrad} bins is too large (limit 5e7)")
    else:
        if out["r_max"] <= 0:
            _fail("grid.r_max", f"must be > 0, got {out['r_max']}")
    return out


def grid_extent(scene: str, grid: dict[str, Any]) -> float:
    """Largest distance from the origin of any point of the tally grid."""
    if scene == "pencil":
        return math.hypot(grid["rho_max"], max(abs(grid["z_min"]), abs(grid["z_max"])))
    return grid["r_max"]


def make_config(values: dict[str, Any] | None = None, **overrides: Any) -> SimConfig:
    """Build a validated :class:`SimConfig` from a mapping plus keyword overrides."""
    merged: dict[str, Any] = dict(values or {})
    merged.update({k: v for k, v in overrides.items() if v is not None})
    unknown = sorted(set(merged) - set(FIELDS))
    if unknown:
        _fail(unknown[0], f"unknown setting (known: {', '.join(FIELDS)})")
    base = SimConfig()
    kw: dict[str, Any] = {}
    for name, f in FIELDS.items():
        value = merged.get(name, getattr(base, name) if name != "grid" else {})
        if name in ("scene", "backend", "estimator", "weighting"):
            choices = {"scene": SCENES, "backend": BACKENDS,
                       "estimator": ESTIMATORS, "weighting": WEIGHTINGS}[name]
            value = _choice(name, value, choices)
        elif name == "include_uncollided":
            value = _as_bool(name, value)
        elif name == "orders":
            value = None if value is None else _as_bool(name, value)
        elif name == "grid":
            if not isinstance(value, dict):
                _fail("grid", f"expected a mapping, got {value!r}")
        else:
            value = _as_number(name, value, int if isinstance(getattr(base, name), int) else float)
        kw[name] = value
    cfg = SimConfig(**kw)
    if cfg.orders is None:
        cfg.orders = cfg.scene == "pencil"
    if not abs(cfg.g) < 1:
        _fail("g", f"|g| must be < 1 (Henyey-Greenstein), got {cfg.g}")
    if not 0 <= cfg.albedo <= 1:
        _fail("albedo", f"must lie in [0, 1], got {cfg.albedo}")
    if cfg.photons <= 0:
        _fail("photons", f"must be a positive integer, got {cfg.photons}")
    if cfg.photons > 10**13:
        _fail("photons", f"at most 1e13 per run (split into chunks), got {cfg.photons}")
    if not 0 <= cfg.seed < 2**63:
        _fail("seed", f"must be an integer in [0, 2^63), got {cfg.seed}")
    if not 0 <= cfg.chunk < 2**31:
        _fail("chunk", f"must be an integer in [0, 2^31), got {cfg.chunk}")
    if not 2 <= cfg.batches <= 4096:
        _fail("batches", f"must lie in [2, 4096], got {cfg.batches}")
    if cfg.batches > cfg.photons:
        _fail("batches", f"more batches ({cfg.batches}) than photons ({cfg.photons})")
    if cfg.threads < 0:
        _fail("threads", f"must be >= 0 (0 = all cores), got {cfg.threads}")
    if not 0 < cfg.roulette_threshold < 1:
        _fail("roulette_threshold", f"must lie in (0, 1), got {cfg.roulette_threshold}")
    if not (cfg.order_split == 0 or 2 <= cfg.order_split <= MAX_ORDER_SPLIT):
        _fail("order_split", f"must be 0 (off) or an integer in [2, {MAX_ORDER_SPLIT}], "
              f"got {cfg.order_split}")
    if not 0 < cfg.roulette_survival <= 1:
        _fail("roulette_survival", f"must lie in (0, 1], got {cfg.roulette_survival}")
    cfg.grid = _check_grid(cfg.scene, cfg.grid)
    if cfg.scene == "pencil" and cfg.orders:
        g = cfg.grid
        nrad = 3 * g["n_rho"] * g["n_z"] * g["n_theta"] * g["n_phi"]
        if nrad > 50_000_000:
            _fail("grid", f"radiance tallies of {nrad} bins with orders on (total, single, "
                  "multiple) are too large (limit 5e7; or set orders: false)")
    extent = grid_extent(cfg.scene, cfg.grid)
    if not cfg.cutoff_radius > extent:
        _fail("cutoff_radius", f"must exceed the tally grid's extent ({extent:.4g} mfp), "
              f"got {cfg.cutoff_radius}")
    return cfg


def load_yaml(path: str | Path) -> dict[str, Any]:
    """Read a YAML scene/config file into a mapping (errors name the file)."""
    import yaml

    p = Path(path)
    try:
        text = p.read_text()
    except OSError as exc:
        raise ScatterlibError(f"cannot read config file {p}: {exc.strerror}") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ScatterlibError(f"config file {p} is not valid YAML: "
                              f"{str(exc).splitlines()[0]}") from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ScatterlibError(f"config file {p} must hold a mapping of settings")
    return data


def parse_assignment(text: str) -> tuple[str, Any]:
    """Parse ``key=value`` (``grid.n_rho=30`` for grid settings) from ``--set``."""
    import yaml

    if "=" not in text:
        raise ScatterlibError(f"--set expects key=value, got {text!r}")
    key, raw = text.split("=", 1)
    try:
        value = yaml.safe_load(raw)
    except yaml.YAMLError:
        value = raw
    return key.strip(), value


def apply_assignment(values: dict[str, Any], key: str, value: Any) -> None:
    if key.startswith("grid."):
        values.setdefault("grid", {})
        values["grid"] = dict(values["grid"])
        values["grid"][key[5:]] = value
    else:
        values[key] = value


def config_from_json(text: str) -> SimConfig:
    return make_config(json.loads(text))
