"""Run configuration (TOML): parsing, defaults and range checks with messages naming the parameter."""
from __future__ import annotations

import tomllib
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from .errors import RockfallInputError

Number = float | str  # a constant, or a raster path (relative to the config file)


@dataclass
class BlockConfig:
    density: float = 2590.0          # kg/m3 (Table 6-1)
    radius_mean: float = 0.3         # m
    radius_sd: float = 0.1           # m, normal distribution truncated to [radius_min, radius_max]
    radius_min: float = 0.1
    radius_max: float = 0.5
    start_velocity: float = 1.0      # m/s, horizontal along the steepest descent
    start_spin: float = 0.5          # rad/s (recorded; the lumped mass does not use it)


@dataclass
class MotionConfig:
    gravity: float = 9.81
    stop_velocity: float = 0.25              # m/s: a rolling block slower than this stops where the slope holds it
    rolling_transition_velocity: float = 0.5  # m/s: rebound normal velocity below which the block rolls
    pit_reversals: int = 5                   # stalls on slopes too steep to hold before "pit" is declared
    max_time: float = 600.0                  # s of motion per block
    max_impacts: int = 10_000                # impacts per block


@dataclass
class StochasticConfig:
    """Standard deviations as fractions of the mean (normal distribution), Table 6-1: 5 %."""
    restitution_sd: float = 0.05        # per impact, COR_n and COR_t
    friction_sd: float = 0.05           # per rolling step
    start_velocity_sd: float = 0.05     # per trajectory
    young_sd: float = 0.05              # per impact, ground Young's modulus
    start_direction_sd_deg: float = 0.0  # per trajectory, deviation from the steepest descent


@dataclass
class FragmentationConfig:
    enabled: bool = False
    backend: str = "module"         # "module": the real fragmentation package; "test-double": rockfall's stand-in
    model: str = ""                 # model file (backend "module")
    clamp: bool = False
    max_generation: int = 1         # fragments of this generation do not break again
    min_radius: float = 0.0         # m: blocks smaller than this are not offered to the model
    min_velocity: float = 0.0       # m/s: slower impacts are not offered (rebound with restitution)
    young_c: float = 59.0e9         # Pa, micro-parameters of the block material (Table 6-1)
    cohesion: float = 108.5e6       # Pa
    friction_deg: float = 57.0      # deg
    tensile: float = 26.2e6         # Pa


@dataclass
class OutputConfig:
    trajectories: bool = True
    plots: bool = True
    batch_size: int = 2000          # blocks traced together; each batch is saved as it finishes
    plot_trajectories: int = 200    # trajectories drawn on the map


@dataclass
class RunConfig:
    dtm: Path
    sources: Path
    cor_n: Number
    cor_t: Number
    rolling_friction: Number
    young: Number
    seed: int = 0
    name: str = "run"
    block: BlockConfig = field(default_factory=BlockConfig)
    motion: MotionConfig = field(default_factory=MotionConfig)
    stochastic: StochasticConfig = field(default_factory=StochasticConfig)
    fragmentation: FragmentationConfig = field(default_factory=FragmentationConfig)
    output: OutputConfig = field(default_factory=OutputConfig)
    barrier: list[list[float]] | None = None    # polyline [[x, y], ...]
    section: list[list[float]] | None = None    # profile line [[x, y], [x, y]]

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        return {k: (str(v) if isinstance(v, Path) else v) for k, v in d.items()}


def _check(name: str, value: float, lo: float, hi: float, lo_open: bool = False) -> None:
    ok = (value > lo if lo_open else value >= lo) and value <= hi
    if not ok:
        bracket = "(" if lo_open else "["
        raise RockfallInputError(f"{name} = {value} is outside the allowed range {bracket}{lo}, {hi}]")


def _section(raw: dict, key: str, cls: type) -> Any:
    table = raw.get(key, {})
    if not isinstance(table, dict):
        raise RockfallInputError(f"[{key}] must be a table")
    known = set(cls.__dataclass_fields__)
    unknown = set(table) - known
    if unknown:
        raise RockfallInputError(f"[{key}]: unknown parameter(s) {sorted(unknown)}; allowed: {sorted(known)}")
    return cls(**table)


def _resolve(base: Path, value: Any, name: str) -> Number:
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return float(value)
    if isinstance(value, str):
        return (base / value).resolve()
    raise RockfallInputError(f"{name} must be a number or a raster path, got {value!r}")


def _polyline(value: Any, name: str, min_points: int) -> list[list[float]] | None:
    if value is None:
        return None
    try:
        pts = [[float(p[0]), float(p[1])] for p in value]
    except (TypeError, ValueError, IndexError):
        raise RockfallInputError(f"{name} must be a list of [x, y] points") from None
    if len(pts) < min_points:
        raise RockfallInputError(f"{name} needs at least {min_points} points, got {len(pts)}")
    return pts


def validate(cfg: RunConfig) -> RunConfig:
    b, m, s, f, o = cfg.block, cfg.motion, cfg.stochastic, cfg.fragmentation, cfg.output
    _check("block.density", b.density, 0, 1e5, lo_open=True)
    _check("block.radius_min", b.radius_min, 0, b.radius_max, lo_open=True)
    _check("block.radius_mean", b.radius_mean, b.radius_min, b.radius_max)
    _check("block.radius_sd", b.radius_sd, 0, 10)
    _check("block.start_velocity", b.start_velocity, 0, 1e3, lo_open=True)
    _check("block.start_spin", b.start_spin, 0, 1e4)
    _check("motion.gravity", m.gravity, 0, 100, lo_open=True)
    _check("motion.stop_velocity", m.stop_velocity, 0, 100, lo_open=True)
    _check("motion.rolling_transition_velocity", m.rolling_transition_velocity, 0, 100)
    _check("motion.pit_reversals", m.pit_reversals, 1, 1e6)
    _check("motion.max_time", m.max_time, 0, 1e6, lo_open=True)
    _check("motion.max_impacts", m.max_impacts, 1, 1e9)
    for k in ("restitution_sd", "friction_sd", "start_velocity_sd", "young_sd"):
        _check(f"stochastic.{k}", getattr(s, k), 0, 1)
    _check("stochastic.start_direction_sd_deg", s.start_direction_sd_deg, 0, 90)
    if f.backend not in ("module", "test-double"):
        raise RockfallInputError(f"fragmentation.backend = {f.backend!r}; allowed: 'module', 'test-double'")
    _check("fragmentation.max_generation", f.max_generation, 0, 100)
    _check("fragmentation.min_radius", f.min_radius, 0, 100)
    _check("fragmentation.min_velocity", f.min_velocity, 0, 1e3)
    if f.enabled and f.backend == "module":
        if not f.model:
            raise RockfallInputError("fragmentation.model: a model file is required when fragmentation.enabled = true")
        if not Path(f.model).is_file():
            raise RockfallInputError(f"fragmentation.model: model file '{f.model}' not found "
                                     "(required when fragmentation.enabled = true)")
    _check("output.batch_size", o.batch_size, 1, 1e7)
    for name in ("cor_n", "cor_t"):
        v = getattr(cfg, name)
        if isinstance(v, float):
            _check(f"ground.{name}", v, 0, 1)
    if isinstance(cfg.rolling_friction, float):
        _check("ground.rolling_friction", cfg.rolling_friction, 0, 10)
    if isinstance(cfg.young, float):
        _check("ground.young", cfg.young, 0, 1e13, lo_open=True)
    return cfg


def load_config(path: str | Path) -> RunConfig:
    """Read and check a run configuration; relative paths are relative to the config file."""
    path = Path(path)
    if not path.is_file():
        raise RockfallInputError(f"config file '{path}' not found")
    try:
        raw = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as e:
        raise RockfallInputError(f"config file '{path}': {e}") from None
    return config_from_dict(raw, path.parent.resolve())


def config_from_dict(raw: dict, base: Path) -> RunConfig:
    allowed = {"seed", "name", "terrain", "sources", "ground", "block", "motion", "stochastic",
               "fragmentation", "output", "barrier", "section"}
    unknown = set(raw) - allowed
    if unknown:
        raise RockfallInputError(f"unknown top-level key(s) {sorted(unknown)}; allowed: {sorted(allowed)}")
    try:
        dtm = raw["terrain"]["dtm"]
        src = raw["sources"]["raster"]
        ground = raw["ground"]
        g = {k: _resolve(base, ground[k], f"ground.{k}") for k in ("cor_n", "cor_t", "rolling_friction", "young")}
    except KeyError as e:
        raise RockfallInputError(f"missing required parameter {e} (need terrain.dtm, sources.raster, "
                                 "ground.cor_n, ground.cor_t, ground.rolling_friction, ground.young)") from None
    seed = raw.get("seed", 0)
    if not isinstance(seed, int) or seed < 0:
        raise RockfallInputError(f"seed = {seed!r} must be a non-negative integer")
    frag = _section(raw, "fragmentation", FragmentationConfig)
    if frag.model:
        frag.model = str((base / frag.model).resolve())
    cfg = RunConfig(
        dtm=(base / dtm).resolve(), sources=(base / src).resolve(), seed=seed, name=str(raw.get("name", "run")),
        block=_section(raw, "block", BlockConfig), motion=_section(raw, "motion", MotionConfig),
        stochastic=_section(raw, "stochastic", StochasticConfig), fragmentation=frag,
        output=_section(raw, "output", OutputConfig),
        barrier=_polyline(raw.get("barrier", {}).get("points"), "barrier.points", 2),
        section=_polyline(raw.get("section", {}).get("points"), "section.points", 2), **g)
    return validate(cfg)
