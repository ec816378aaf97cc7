"""Sweep configuration: a YAML file validated with pydantic v2, then expanded into cells.

Every error names the config file, the key's path and the allowed values, before any work starts.
"""
from __future__ import annotations

import hashlib
import itertools
import json
from pathlib import Path
from typing import Any, Literal, Union

import numpy as np
import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from attacks import get_attack, validate_attack_params
from watermark.base import get_method, json_default
from watermark.errors import ConfigError, MeshmarkError, ParameterError
from watermark.params import Param
from watermark.plugins import PluginError, PluginSource, ensure_plugins, plugin_sources
from watermark.selfcheck import criterion_of

DISTORTION_METRICS = ("mrms", "hausdorff", "msdm2", "msdm")


def cpu_cores() -> int:
    """The cores this process may run on (its CPU affinity, not the machine's count)."""
    import os

    try:
        return len(os.sched_getaffinity(0)) or 1
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, strict=True)


#: Default relative tolerance of a calibration (of a method's strength and of an attack's).
DEFAULT_TOLERANCE = 0.02


class CalibrateSpec(_Strict):
    """Find the strength that puts the watermarked mesh at ``target`` (per model and key)."""

    metric: Literal["mrms", "msdm2", "msdm"]
    target: float = Field(gt=0)
    param: str = "alpha"
    tolerance: float = Field(DEFAULT_TOLERANCE, gt=0, lt=1)


class MethodSpec(_Strict):
    name: str
    params: dict[str, Any] = Field(default_factory=dict)
    label: str | None = None
    calibrate: CalibrateSpec | None = None
    # the embedding's read-back criterion (watermark.selfcheck.CRITERIA); none: the method's declared one
    selfcheck: Literal["exact", "detect", "off"] | None = None


class AttackCalibrateSpec(_Strict):
    """Equal damage (issue 25): search the attack's float parameter ``param`` until ``metric`` of
    the attacked mesh against the watermarked one is within ``tolerance`` of ``target`` (per cell;
    a list of targets is a grid axis). ``param`` may be left out when the attack has one float
    parameter. ``ceiling``: an attack whose damage cannot land on the target (it saturates below
    it or jumps over it) is scored at the most damage it did below the target
    (``attack_calib_reached`` says how much) instead of failing its cell."""

    metric: Literal["mrms", "hausdorff", "msdm2"]
    target: Union[float, list[float]]
    param: str | None = None
    tolerance: float = Field(DEFAULT_TOLERANCE, gt=0, lt=1)
    ceiling: bool = False

    @field_validator("target")
    @classmethod
    def _target(cls, v):
        values = v if isinstance(v, list) else [v]
        if not values or any(not t > 0 for t in values):
            raise ValueError("calibration targets must be > 0 (a number or a non-empty list)")
        return v


class AttackSpec(_Strict):
    name: str
    levels: Union[dict[str, Any], list[dict[str, Any]]] = Field(default_factory=dict)
    calibrate: AttackCalibrateSpec | None = None


class NullSpec(_Strict):
    """Null-hypothesis (H0) extractions run beside every cell (``docs/detection-statistics.md``).

    unwatermarked: the cell's attack, with the cell's seed, applied to the unwatermarked original
    and extracted with the group's record (rows ``hypothesis = h0_unwatermarked``).
    wrong_keys: the watermarked and attacked mesh of the cell extracted again with this many wrong
    keys, the record's key replaced by keys derived from the true one (``h0_wrong_key``).
    attack_metrics: also measure ``attack_metrics`` on the unwatermarked rows (the attack's
    distortion of the original; off by default: no statistic needs it and it doubles the metric
    cost). Wrong-key rows copy the cell's values (same mesh) either way.
    """

    unwatermarked: bool = False
    wrong_keys: int = Field(0, ge=0, le=1000)
    attack_metrics: bool = False

    @property
    def enabled(self) -> bool:
        return self.unwatermarked or self.wrong_keys > 0


class SweepConfig(_Strict):
    name: str = "sweep"
    # modules or .py files (relative to the config) imported first, here and in every worker: they
    # may register methods and attacks (docs/plugins.md). A config runs code only through these
    # and through the templates of a 'command' method.
    plugins: list[str] = Field(default_factory=list)
    output: str = "results/sweep"
    seed: int = Field(0, ge=0)
    trials: int = Field(1, ge=1, le=1000)
    jobs: int | None = Field(None, ge=1, le=256)  # worker processes; none: one per core
    models: list[str] = Field(min_length=1)
    methods: list[MethodSpec] = Field(default_factory=list)  # `meshmark run` needs one; `attack-set` none
    keys: Union[int, list[int]] = 1
    attacks: list[AttackSpec] = Field(default_factory=lambda: [AttackSpec(name="none")], min_length=1)
    metrics: list[str] = Field(default_factory=lambda: ["mrms", "hausdorff"])
    attack_metrics: list[str] = Field(default_factory=lambda: ["mrms"])
    plots: bool = True
    null_runs: NullSpec = Field(default_factory=NullSpec)
    # execution (docs/scaling.md): the engine, a dask scheduler address (tcp://HOST:PORT; implies
    # dask; none: a dask LocalCluster of ``jobs`` workers), and whether to keep the meshes
    executor: Literal["local", "dask"] = "local"
    scheduler: str | None = None
    save_meshes: bool = False
    threads: int | None = Field(None, ge=1, le=256)  # native threads per worker; none: cores / jobs

    @property
    def workers(self) -> int:
        """``jobs``, or one worker process per core this process may use when it is not set."""
        return self.jobs or cpu_cores()

    @field_validator("keys")
    @classmethod
    def _keys(cls, v):
        if isinstance(v, int):
            if not 1 <= v <= 10000:
                raise ValueError("a key count must be in [1, 10000]")
        elif not v or any(k < 0 for k in v):
            raise ValueError("keys must be a non-empty list of non-negative integers")
        return v

    @field_validator("metrics", "attack_metrics")
    @classmethod
    def _metrics(cls, v):
        for name in v:
            if name not in DISTORTION_METRICS:
                raise ValueError(f"unknown metric {name!r}; allowed: {', '.join(DISTORTION_METRICS)}")
        return v


def _fields_at(loc: tuple) -> list[str]:
    """Field names of the (nested) model at ``loc`` ('methods', 0) -> MethodSpec's fields."""
    model = SweepConfig
    for part in loc:
        if isinstance(part, int):
            continue
        ann = model.model_fields[part].annotation
        inner = [a for a in getattr(ann, "__args__", (ann,)) if isinstance(a, type) and issubclass(a, BaseModel)]
        inner += [b for a in getattr(ann, "__args__", ()) for b in getattr(a, "__args__", ())
                  if isinstance(b, type) and issubclass(b, BaseModel)]
        if not inner:
            break
        model = inner[0]
    return list(model.model_fields)


def _format_validation(exc: ValidationError, path: Path) -> str:
    err = exc.errors()[0]
    loc = ".".join(str(x) for x in err["loc"]) or "(top level)"
    msg = err["msg"]
    if err["type"] == "extra_forbidden":
        msg = f"unknown key; allowed: {', '.join(_fields_at(err['loc'][:-1]))}"
    more = f" (+{len(exc.errors()) - 1} more)" if len(exc.errors()) > 1 else ""
    return f"{path}: {loc}: {msg}{more}"


def load_config(path: str | Path) -> tuple[SweepConfig, str]:
    """Read and validate a sweep YAML. Returns the config and the file's text."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read config: {exc.strerror}") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        first = str(exc).splitlines()[0]
        raise ConfigError(f"{path}: not valid YAML (only plain YAML is accepted): {first}") from None
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: the config must be a mapping of keys, got {type(data).__name__}")
    if None in data:  # a bare ``null:`` key is YAML's null value, not the string "null"
        raise ConfigError(f"{path}: a key reads as YAML null (a bare 'null:' or '~:'); the null-hypothesis "
                          f"runs are configured under 'null_runs'")
    return validate_config(data, path), text


def validate_config(data: dict, path: str | Path = "<config>") -> SweepConfig:
    """A config mapping checked: its ``plugins`` imported first (they may register the methods and
    attacks the rest names), then every key. ``path`` names the config in messages and is the
    folder relative paths start from."""
    path = Path(path)
    plugins = data.get("plugins", [])
    if isinstance(plugins, list):  # a wrong type is reported by the validation below
        try:
            ensure_plugins(plugin_sources(plugins, path.parent), where=f"{path}: plugins")
        except PluginError as exc:
            raise ConfigError(str(exc) if str(exc).startswith(str(path)) else f"{path}: {exc}") from None
    try:
        return SweepConfig.model_validate(data)
    except ValidationError as exc:
        raise ConfigError(_format_validation(exc, path)) from None


def load_sweep_config(config: str | Path | dict | SweepConfig, config_path: str | Path | None = None
                      ) -> tuple[SweepConfig, str, Path]:
    """(config, its text for the manifest, the path that names it and anchors its relative paths)."""
    if isinstance(config, SweepConfig):
        path = Path(config_path) if config_path else Path("<config>")
        return config, _yaml_text(config.model_dump(mode="json")), path
    if isinstance(config, dict):
        path = Path(config_path) if config_path else Path("<config>")
        return validate_config(dict(config), path), _yaml_text(config), path
    path = Path(config)
    cfg, text = load_config(path)
    return cfg, text, path


def _yaml_text(data: dict) -> str:
    return yaml.safe_dump(data, sort_keys=False)


def config_plugins(cfg: SweepConfig, path: str | Path) -> tuple[PluginSource, ...]:
    """The config's ``plugins:`` resolved relative to its folder (imported in this process)."""
    path = Path(path)
    try:
        sources = plugin_sources(cfg.plugins, path.parent, where=f"{path}: plugins")
        ensure_plugins(sources, where=f"{path}: plugins")
    except PluginError as exc:
        raise ConfigError(str(exc)) from None
    return sources


# -- grid expansion ----------------------------------------------------------------------------
def expand_grid(values: dict[str, Any] | list[dict[str, Any]], specs: tuple[Param, ...]) -> list[dict]:
    """Expand ``{p: [a, b], q: c}`` into the product of the list-valued axes.

    A YAML list is a grid axis, except for a parameter of kind ``list``, where a list of lists is
    the axis and a flat list one value. An explicit list of dicts is taken as it is.
    """
    if isinstance(values, list):
        return [dict(v) for v in values]
    kinds = {p.name: p.kind for p in specs}
    axes = []
    for name, v in values.items():
        is_axis = isinstance(v, list) and (kinds.get(name) != "list" or (v and isinstance(v[0], list)))
        axes.append([(name, x) for x in v] if is_axis else [(name, v)])
    return [dict(combo) for combo in itertools.product(*axes)]


def derive_keys(cfg: SweepConfig) -> list[int]:
    if isinstance(cfg.keys, list):
        return [int(k) for k in cfg.keys]
    return [int(k) for k in np.random.SeedSequence([cfg.seed, 0x6B6579]).generate_state(cfg.keys)]


def derive_wrong_keys(cfg: SweepConfig, key: int) -> tuple[int, ...]:
    """``cfg.null_runs.wrong_keys`` wrong keys for the true ``key``: deterministic, all different from it.

    They depend on the sweep seed and the true key only, so every model and method setting
    embedded with ``key`` is tested with the same wrong keys.
    """
    out = []
    for j in range(cfg.null_runs.wrong_keys):
        k, salt = derive_seed(cfg.seed, "wrong-key", int(key), j), 0
        while k == key or k in out:
            salt += 1
            k = derive_seed(cfg.seed, "wrong-key", int(key), j, salt)
        out.append(k)
    return tuple(out)


def stable_json(obj: Any) -> str:
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), default=json_default)


def derive_seed(*parts: Any) -> int:
    """A 32-bit seed from a stable hash of the parts (same parts, same seed, on any machine)."""
    return int.from_bytes(hashlib.sha256(stable_json(parts).encode()).digest()[:4], "little")


def validated_grids(cfg: SweepConfig, path: Path):
    """Validate every method/attack name and grid point; returns (method_points, attack_points).

    method_points: list of (method name, label, full params dict, calibration dict or None, the
    self-check criterion given on the entry or None: the method's declared one).
    attack_points: list of (attack name, full params dict, calibration dict or None): a
    calibrated attack entry gives one point per level and target.
    """
    methods = []
    for i, spec in enumerate(cfg.methods):
        where = f"{path}: methods.{i}"
        try:
            method = get_method(spec.name)
            grid = expand_grid(spec.params, method.params)
            if not grid:
                raise ParameterError("params: the grid is empty")
            calib = None
            if spec.calibrate is not None:
                kinds = {q.name: q.kind for q in method.params}
                if kinds.get(spec.calibrate.param) != "float":
                    floats = ", ".join(k for k, v in kinds.items() if v == "float")
                    raise ParameterError(f"calibrate.param: method {spec.name} has no float parameter "
                                         f"{spec.calibrate.param!r}; its float parameters: {floats}")
                calib = spec.calibrate.model_dump()
            criterion_of(method, spec.selfcheck)  # a method's declared criterion is checked here too
            for point in grid:
                methods.append((spec.name, spec.label, method.validate(point), calib, spec.selfcheck))
        except MeshmarkError as exc:
            raise ConfigError(f"{where}: {exc}") from None
    attacks = []
    for i, spec in enumerate(cfg.attacks):
        where = f"{path}: attacks.{i}"
        try:
            atk = get_attack(spec.name)
            grid = expand_grid(spec.levels, atk.params)
            if not grid:
                raise ParameterError("levels: the grid is empty")
            calibs = _attack_calibrations(spec, atk)
            for point in grid:
                full = validate_attack_params(spec.name, point)
                attacks.extend((spec.name, full, c) for c in calibs)
        except MeshmarkError as exc:
            raise ConfigError(f"{where}: {exc}") from None
    return methods, attacks


def _attack_calibrations(spec: AttackSpec, atk) -> list[dict | None]:
    """The calibrations of an attack entry, one per target ([None] when it is not calibrated)."""
    c = spec.calibrate
    if c is None:
        return [None]
    floats = [p.name for p in atk.params if p.kind == "float"]
    param = c.param
    if param is None:
        if len(floats) != 1:
            raise ParameterError(f"calibrate.param: attack {spec.name} has {len(floats)} float parameters "
                                 f"({', '.join(floats) or 'none'}); name the one to calibrate")
        param = floats[0]
    elif param not in floats:
        raise ParameterError(f"calibrate.param: attack {spec.name} has no float parameter {param!r}; its float "
                             f"parameters: {', '.join(floats) or 'none'}")
    targets = c.target if isinstance(c.target, list) else [c.target]
    extra = {"ceiling": True} if c.ceiling else {}  # absent when off: the cells stored before it keep their keys
    return [{"metric": c.metric, "target": float(t), "param": param, "tolerance": c.tolerance, **extra}
            for t in targets]
