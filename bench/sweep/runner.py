"""The sweep runner: embed once per (model, method setting, key), attack, extract, measure.

The sweep is the product models x method settings x keys x attacks x levels x trials. Work is
split into *groups* (one embedding each) that run in worker processes; a group's cells reuse its
watermarked mesh. Rows come back in plan order whatever the number of workers, so the CSV is the
same for ``--jobs 1`` and ``--jobs N`` (timing columns aside). With an output folder, every
finished cell is stored at once under ``OUT/cells`` and a later run skips it (``bench.sweep.store``);
groups run on a local process pool or on Dask (``bench.sweep.executors``; ``docs/scaling.md``).

Null-hypothesis runs (config ``null_runs``, see ``docs/detection-statistics.md``): after a cell's row
(``hypothesis = h1``) come, in this order, the same attack with the same seed applied to the
unwatermarked original and extracted with the group's record (``h0_unwatermarked``), then the
cell's attacked mesh (attacked once) extracted with each wrong key of the group
(``h0_wrong_key``, the record's key replaced; ``extract_key`` says which). The h1 rows are the
same with or without null runs.
"""
from __future__ import annotations

import functools
import os
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path

from attacks import AttackerView, apply_attack, get_attack
from watermark.base import check_record, get_method
from watermark.errors import ConfigError, MeshmarkError
from watermark.mesh import Mesh, load_mesh, load_mesh_with_report
from watermark.plugins import PluginSource, ensure_plugins

from bench import metrics as metric_lib
from .config import (SweepConfig, config_plugins, derive_keys, derive_seed, derive_wrong_keys, stable_json,
                     validated_grids)
from .memory import return_free_memory

H1, H0_UNWATERMARKED, H0_WRONG_KEY = "h1", "h0_unwatermarked", "h0_wrong_key"


@dataclass(frozen=True)
class Group:
    index: int
    model: str  # as written in the config
    model_path: str  # resolved path or built-in name
    method: str
    method_label: str
    method_params: dict
    key: int
    wrong_keys: tuple[int, ...] = ()  # null runs: extract the attacked mesh with these keys too
    null_unwatermarked: bool = False  # null runs: attack and extract the unwatermarked original too
    null_metrics: bool = False  # null runs: measure attack_metrics on the unwatermarked rows too
    calibrate: dict | None = None  # strength calibration (bench.sweep.calibrate): metric, target, param, tolerance
    plugins: tuple[PluginSource, ...] = ()  # the config's plugins: imported by every worker before the group
    selfcheck: str | None = None  # the embedding's read-back criterion (watermark.selfcheck); None: the method's

    def columns(self) -> dict:
        """The CSV columns every row of the group shares (before its embedding adds its own)."""
        return {"model": self.model, "method": self.method, "method_label": self.method_label,
                "method_params": stable_json(self.method_params), "key": self.key}

    def row_specs(self) -> list[tuple[str, int]]:
        """(hypothesis, key used for extraction) of the rows of one cell, in CSV order."""
        return ([(H1, self.key)] + ([(H0_UNWATERMARKED, self.key)] if self.null_unwatermarked else [])
                + [(H0_WRONG_KEY, k) for k in self.wrong_keys])


@dataclass(frozen=True)
class Cell:
    attack: str
    family: str
    level: dict
    trial: int
    seed: int
    calibrate: dict | None = None  # equal damage: metric, target, param, tolerance (bench.sweep.calibrate)
    attacker_seed: int | None = None  # a knows="method" attack: its keys derive from this (None otherwise)

    def level_columns(self) -> dict:
        """The level as the CSV shows it: a calibrated cell's target is part of it."""
        if self.calibrate is None:
            return self.level
        return dict(self.level, calibrate=f"{self.calibrate['metric']}={self.calibrate['target']:g}")


@dataclass
class Plan:
    groups: list[Group]
    cells_by_model: dict[str, list[Cell]]  # the same attack cells for every group of a model
    models: dict[str, dict] = field(default_factory=dict)  # per model: path, size, sha256, load report

    @property
    def n_cells(self) -> int:
        return sum(len(self.cells_by_model[g.model]) for g in self.groups)

    @property
    def n_rows(self) -> int:
        """CSV rows: one per cell, plus the null-hypothesis rows."""
        return sum(len(self.cells_by_model[g.model]) * len(g.row_specs()) for g in self.groups)


def make_plan(cfg: SweepConfig, config_path: Path) -> Plan:
    """Validate every name and level, resolve models, and lay out groups and cells.

    The config's ``plugins:`` are resolved relative to it and imported here (idempotent:
    ``bench.sweep.config.load_config`` imported them before validating); every group carries them to
    its worker."""
    base = config_path.parent
    plugins = config_plugins(cfg, config_path)
    if not cfg.methods:
        raise ConfigError(f"{config_path}: methods: a sweep needs at least one method")
    method_points, attack_points = validated_grids(cfg, config_path)
    keys = derive_keys(cfg)
    groups, cells_by_model = [], {}
    model_reports = {}
    for i, model in enumerate(cfg.models):
        # every model is read (and cached for the workers) before any work starts
        path, mesh, model_reports[model] = load_model(base, model, f"{config_path}: models.{i}")
        _MODELS[path] = mesh
        cells_by_model[model] = model_cells(cfg, model, attack_points)
        for mname, label, params, calib, selfcheck in method_points:
            for key in keys:
                groups.append(Group(len(groups), model, path, mname, label or mname, params, key,
                                    derive_wrong_keys(cfg, key), cfg.null_runs.unwatermarked,
                                    cfg.null_runs.attack_metrics, calib, plugins, selfcheck))
    return Plan(groups, cells_by_model, model_reports)


def load_model(base: Path, model: str, where: str) -> tuple[str, Mesh, dict]:
    """(resolved path, mesh, manifest entry: path, sizes, SHA-256, load report) of a config's
    ``model`` (relative to ``base``, or a built-in ``pymeshlab:`` name); a ``ConfigError`` at ``where``."""
    path = model if model.startswith("pymeshlab:") else str((base / os.path.expanduser(model)).resolve())
    try:
        mesh, report = load_mesh_with_report(path)
    except MeshmarkError as exc:
        raise ConfigError(f"{where}: {exc}") from None
    return path, mesh, {"path": path, "n_vertices": mesh.n_vertices, "n_faces": mesh.n_faces,
                        "sha256": mesh.sha256, "load": report.to_dict()}


def model_cells(cfg: SweepConfig, model: str, attack_points: list[tuple]) -> list[Cell]:
    """The attack cells of ``model`` (as written in the config): attacks x levels x trials.

    ``attack_points``: (name, level) or (name, level, calibration or None)."""
    cells = []
    for name, level, *rest in attack_points:
        calib = rest[0] if rest else None
        atk = get_attack(name)
        for trial in range(cfg.trials if atk.random else 1):
            cell = Cell(name, atk.family, level, trial, 0, calib)
            # one seed per (model, attack, level, trial), shared by every method setting and key:
            # methods are compared on the same attacked realisations (common random numbers)
            seed = derive_seed(cfg.seed, model, name, cell.level_columns(), trial)
            # a method-aware attacker's keys: the same for every level of the attack (the colluders
            # of k = 2 are among those of k = 8)
            attacker = derive_seed(cfg.seed, model, name, "attacker", trial) if atk.knows == "method" else None
            cells.append(Cell(name, atk.family, level, trial, seed, calib, attacker))
    return cells


_MODELS: dict[str, "Mesh"] = {}  # loaded by make_plan; forked workers inherit it


def _model(path: str):
    if path not in _MODELS:
        _MODELS[path] = load_mesh(path)
    return _MODELS[path]


def _one_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0] if text else ''}"[:500]


@dataclass
class Embedding:
    """A group's embedding, computed once and shared by its cells (``embed_group``).

    ``watermarked`` is None when the embedding failed; ``error`` then says why."""
    base_row: dict
    watermarked: Mesh | None = None
    record: dict | None = None
    error: str | None = None
    params: dict | None = None  # the parameters embedded with, the calibrated strength put in
    strength_param: str = "alpha"  # the calibrated parameter (alpha when not calibrated)


def embed_group(group: Group, embed_metrics: list[str]) -> Embedding:
    """Embed (with calibration when the group asks for it) and measure the embedding metrics."""
    base_row = group.columns()
    try:
        ensure_plugins(group.plugins)
        original = _model(group.model_path)
        base_row.update(n_vertices=original.n_vertices, n_faces=original.n_faces)
        method = get_method(group.method)
        t0 = time.perf_counter()
        params, strength_param = dict(group.method_params), "alpha"
        if group.calibrate:
            from .calibrate import calibrate

            c = calibrate(method, original, group.key, group.method_params, **group.calibrate)
            watermarked, record = c.watermarked, c.record
            base_row.update(strength=c.strength, calib_target=c.target, calib_reached=c.reached,
                            calib_evaluations=c.evaluations)
            params[c.param], strength_param = c.strength, c.param
        else:
            watermarked, record = method.embed(original, group.key, **group.method_params)
        base_row["t_embed_s"] = time.perf_counter() - t0  # an error row of the self-check keeps this
        check_record(record, method.name)
        from watermark.selfcheck import check_embedding, storage_for  # issue 16: as save_meshes stores it

        check_embedding(method, original, watermarked, record, storage_for(".ply"), group.selfcheck)
        for name, value in metric_lib.measure(embed_metrics, original, watermarked).items():
            base_row[f"embed_{name}"] = value
        metric_lib.release(original)  # a large original's grid: the attacks are measured against the watermarked copy
        return_free_memory()
        base_row["t_embed_s"] = time.perf_counter() - t0  # with the self-check and the embedding's metrics
    except Exception as exc:
        return Embedding(base_row, error=f"embed: {_one_line(exc)}")
    return Embedding(base_row, watermarked, record, params=params, strength_param=strength_param)


def run_group(group: Group, cells: list[Cell], embed_metrics: list[str], attack_metrics: list[str],
              on_embed=None, on_cell=None) -> list[dict]:
    """Embed once, then run every cell (and its null runs); failures become rows with status=error.

    ``on_embed(watermarked, record)`` is called after a successful embedding and
    ``on_cell(index, cell, rows, attacked)`` after each cell with the cell's rows (the cell store
    and ``save_meshes``, ``bench.sweep.executors``); neither changes the rows."""
    embedding = embed_group(group, embed_metrics)
    if embedding.watermarked is not None and on_embed is not None:
        on_embed(embedding.watermarked, embedding.record)
    return run_cells(group, cells, embedding, attack_metrics, on_cell)


def run_cells(group: Group, cells: list[Cell], embedding: Embedding, attack_metrics: list[str],
              on_cell=None) -> list[dict]:
    """The rows of ``cells`` (each with its null runs) on the group's ``embedding``.

    A failed embedding gives one error row per cell and hypothesis (and calls no ``on_cell``)."""
    if embedding.watermarked is None:  # the whole group fails
        return error_rows(group, cells, embedding.error, embedding.base_row)
    base_row, watermarked, record = embedding.base_row, embedding.watermarked, embedding.record
    ensure_plugins(group.plugins)  # a chunk of cells may run in a worker that did not embed
    original = _model(group.model_path)
    method = get_method(group.method)
    buyers: dict[int, Mesh] = {}  # the other buyers' copies of this group (collusion), by key
    rows = []
    for index, cell in enumerate(cells):
        first = len(rows)
        view = attacker_view(group, embedding, cell, method, original, buyers)
        row = dict(base_row, **_cell_columns(cell), hypothesis=H1, extract_key=group.key)
        attacked = _attack_row(row, cell, watermarked, method, record, original,
                               lambda a: metric_lib.measure(attack_metrics, watermarked, a), view)
        rows.append(row)
        if group.null_unwatermarked:
            rows.append(_null_unwatermarked(group, cell, base_row, method, record, original, attack_metrics, view))
        for wrong in group.wrong_keys:
            # the mesh attacked once above; attack columns copied, no attack time of its own
            h0 = dict(base_row, **_cell_columns(cell), hypothesis=H0_WRONG_KEY, extract_key=wrong)
            h0.update({c: row[c] for c in row if c.startswith("attack_") or c == "n_vertices_attacked"})
            if attacked is None:
                h0.update(status="error", error=row["error"])
            else:
                try:
                    _extract_into(h0, method, attacked, dict(record, key=int(wrong)), original)
                    h0["status"] = "ok"
                except Exception as exc:
                    h0.update(status="error", error=f"extract: {_one_line(exc)}")
            rows.append(h0)
        if on_cell is not None:
            on_cell(index, cell, rows[first:], attacked)
        attacked = None  # not alive through the next cell's attack (a subdivided copy: a GB a million vertices)
        return_free_memory()
    return rows


def error_rows(group: Group, cells: list[Cell], message: str, base_row: dict | None = None) -> list[dict]:
    """One status=error row per cell and hypothesis of a group that could not run."""
    base = base_row or group.columns()
    return [dict(base, **_cell_columns(c), hypothesis=h, extract_key=k, status="error", error=message)
            for c in cells for h, k in group.row_specs()]


def _extract_into(row: dict, method, tested, record: dict, original) -> None:
    t0 = time.perf_counter()
    result = method.extract(tested, record, original)
    row["t_extract_s"] = time.perf_counter() - t0
    row.update(rho=result.rho, p_value=result.p_value, ber=result.ber, detected=result.detected,
               n_watermarked=result.n_watermarked)


@functools.lru_cache(maxsize=4096)
def _unwatermarked_attack_metrics(model_path: str, attack: str, level_json: str, seed: int,
                                  names: tuple[str, ...]) -> tuple[tuple[str, float], ...]:
    """Distortion of the attack on the original: the same for every method setting and key of a model."""
    import json

    original = _model(model_path)
    attacked = apply_attack(attack, original, seed, **json.loads(level_json))
    return tuple(metric_lib.measure(list(names), original, attacked).items())


N_ATTACKER_KEYS = 16  # keys in an AttackerView (collusion pools up to 16 copies)


def attacker_keys(attacker_seed: int, owner_key: int, n: int = N_ATTACKER_KEYS) -> tuple[int, ...]:
    """``n`` distinct attacker-side keys from the cell's attacker seed, none equal to the owner's."""
    out, j = [], 0
    while len(out) < n:
        k = derive_seed("attacker-key", int(attacker_seed), j)
        j += 1
        if k != int(owner_key) and k not in out:
            out.append(k)
    return tuple(out)


def attacker_view(group: Group, embedding: Embedding, cell: Cell, method, original: Mesh,
                  buyers: dict) -> AttackerView | None:
    """What a ``knows="method"`` attack of ``cell`` receives (``attacks.registry.AttackerView``):
    the method, the parameters embedded with (calibrated strength in), attacker-side keys and the
    other buyers' copies; None for an ordinary attack. Built from the group's setting and the
    cell's seed; the owner's key enters only to be avoided, and neither it nor the record nor the
    payload is in the view."""
    if cell.attacker_seed is None:
        return None
    params = dict(embedding.params)

    def buyer_copy(key: int) -> Mesh:  # the owner's embedding of the original for another buyer
        if key not in buyers:
            buyers[key] = method.embed(original, int(key), None, **params)[0]
        return buyers[key]

    return AttackerView(method, params, attacker_keys(cell.attacker_seed, group.key), embedding.strength_param,
                        buyer_copy, original.n_vertices)


def _attack_row(row: dict, cell: Cell, target: Mesh, method, record: dict, original: Mesh, measure,
                view: AttackerView | None = None) -> Mesh | None:
    """Attack ``target`` with the cell's attack and seed (calibrated to the cell's target
    distortion of ``target`` when it asks), extract into ``row``, then put ``measure(attacked)``
    in its ``attack_*`` columns; a failure is ``status=error`` naming the stage. Returns the
    attacked mesh (None when the attack failed). ``view``: what a method-aware attack knows."""
    stage = "attack"
    attacked = None
    try:
        t0 = time.perf_counter()
        if cell.calibrate is not None:
            from .calibrate import calibrate_attack

            c = calibrate_attack(cell.attack, target, cell.seed, cell.level, attacker=view, **cell.calibrate)
            attacked = c.watermarked
            row.update(attack_strength=c.strength, attack_calib_target=c.target, attack_calib_reached=c.reached,
                       attack_calib_evaluations=c.evaluations)
        else:
            attacked = apply_attack(cell.attack, target, cell.seed, attacker=view, **cell.level)
        row["t_attack_s"] = time.perf_counter() - t0
        row["n_vertices_attacked"] = attacked.n_vertices
        stage = "extract"
        _extract_into(row, method, attacked, record, original)
        stage = "metric"
        t0 = time.perf_counter()
        for name, value in measure(attacked).items():
            row[f"attack_{name}"] = value
        row["t_metrics_s"] = time.perf_counter() - t0
        row["status"] = "ok"
    except Exception as exc:
        row.update(status="error", error=f"{stage}: {_one_line(exc)}")
        if os.environ.get("MESHMARK_DEBUG"):
            traceback.print_exc()
    return attacked


def _null_unwatermarked(group: Group, cell: Cell, base_row: dict, method, record: dict, original,
                        attack_metrics: list[str], view: AttackerView | None = None) -> dict:
    """H0 row: the cell's attack (same seed) on the unwatermarked original, extracted with the record
    (a calibrated attack calibrated again, against the original)."""
    row = dict(base_row, **_cell_columns(cell), hypothesis=H0_UNWATERMARKED, extract_key=group.key)

    def measure(attacked):
        if not (attack_metrics and group.null_metrics):
            return {}
        if view is not None or cell.calibrate is not None:  # depends on the method setting or key
            return metric_lib.measure(attack_metrics, original, attacked)
        # otherwise the same for every method setting and key of the model: cached
        return dict(_unwatermarked_attack_metrics(group.model_path, cell.attack, stable_json(cell.level),
                                                  cell.seed, tuple(attack_metrics)))

    _attack_row(row, cell, original, method, record, original, measure, view)
    return row


def _cell_columns(cell: Cell) -> dict:
    return {"attack": cell.attack, "attack_family": cell.family, "level": stable_json(cell.level_columns()),
            "trial": cell.trial, "attack_seed": cell.seed}
