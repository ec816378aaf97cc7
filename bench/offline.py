"""The offline protocol: attacked meshes out, the user's detections in, the standard results back.

For a method that cannot be wrapped (a closed binary, a Matlab script, a GUI), the way the Wang
et al. 2010 benchmark was used (``docs/plugins.md``):

1. ``meshmark attack-set CONFIG --watermarked NAME=PATH ... --out SET`` (:func:`write_attack_set`)
   applies every attack x level x trial of the config to each watermarked mesh, seeded exactly as a
   sweep seeds them (the seed is a hash of the config's seed, the model *as written in the config*,
   the attack, the level and the trial: give NAME as it stands under ``models:``), and writes
   ``SET/meshes/<id>.<format>`` (full precision) and ``SET/index.csv``: id, model, attack, family,
   level (JSON), trial, seed, path, the watermarked and attacked sizes, the config's attack
   metrics (attacked vs watermarked), status and error; and ``SET/set.json``: the config, its models
   (the originals' SHA-256) and the **protocol** a sweep of this config has (``bench.sweep.protocol``).
2. The user runs their own extractor on every mesh and writes a CSV with ``id`` and ``bits``
   (a 0/1 string) or ``rho`` (with ``n_watermarked`` for a p-value).
3. ``meshmark score SET/index.csv DETECTIONS.csv --payload BITS --out DIR`` (:func:`score`)
   scores them as the harness scores a built-in method (``watermark.base.score_bits`` /
   ``score_rho``) and writes ``results.csv`` with the standard columns and the same report as
   ``meshmark run``, and a ``manifest.json`` carrying the attack set's protocol (and the setting's
   declared properties, ``bench.sweep.declared``), so that ``meshmark leaderboard`` ranks the rows
   in one league with a sweep of the same config. An attacked mesh without a detection, or a
   detection that does not parse, is a ``status=error`` row naming it.
"""
from __future__ import annotations

import csv
import hashlib
import io
import json
from pathlib import Path
from typing import Callable

from attacks import apply_attack, get_attack
from watermark.base import score_bits, score_rho
from watermark.errors import ConfigError, MeshmarkError
from watermark.mesh import load_mesh_as_given, save_mesh

from . import metrics as metric_lib
from .sweep.config import load_sweep_config, stable_json, validated_grids
from .report.run_report import write_report
from .sweep.results import COLUMNS, atomic_write, format_value, package_versions, rows_to_csv
from .sweep.protocol import fingerprint, protocol
from .sweep.runner import _one_line, load_model, model_cells

INDEX_COLUMNS = ["id", "model", "attack", "attack_family", "level", "trial", "attack_seed", "path",
                 "n_vertices", "n_faces", "n_vertices_attacked", "attack_mrms", "attack_hausdorff",
                 "attack_msdm2", "attack_msdm", "status", "error"]
MESH_FORMATS = ("ply", "off", "obj", "stl")


def parse_watermarked(pairs: list[str]) -> dict[str, str]:
    """``NAME=PATH`` pairs (NAME as written under the config's ``models:``); the last ``=`` splits,
    so a built-in name such as ``pymeshlab:cow=wm.ply`` works."""
    out = {}
    for pair in pairs or ():
        if "=" not in pair:
            raise MeshmarkError(f"--watermarked {pair!r}: expected NAME=PATH (NAME as under the config's models:)")
        name, path = pair.rsplit("=", 1)
        if not name or not path:
            raise MeshmarkError(f"--watermarked {pair!r}: expected NAME=PATH")
        if name in out:
            raise MeshmarkError(f"--watermarked: model {name!r} given twice")
        out[name] = path
    if not out:
        raise MeshmarkError("give at least one --watermarked NAME=PATH")
    return out


def write_attack_set(config, watermarked: dict[str, str], out: str | Path, mesh_format: str = "ply",
                     progress: Callable[[str], None] | None = None) -> list[dict]:
    """Step 1 (module docstring). Returns the index rows; writes ``out/index.csv`` last."""
    if mesh_format not in MESH_FORMATS:
        raise MeshmarkError(f"--format {mesh_format!r}: use one of {', '.join(MESH_FORMATS)}")
    cfg, _, cfg_path = load_sweep_config(config)
    _, attack_points = validated_grids(cfg, cfg_path)
    for name, _level, calib in attack_points:  # what needs the method or the watermarked original
        if calib is not None or get_attack(name).knows != "nothing":
            why = "is calibrated to a distortion" if calib is not None else "knows the watermarking method"
            raise ConfigError(f"{cfg_path}: attack {name} {why}: it runs only in a sweep (meshmark run), "
                              f"not in an offline attack set")
    unknown = [name for name in watermarked if name not in cfg.models]
    if unknown:
        raise ConfigError(f"{cfg_path}: models: {unknown[0]!r} (from --watermarked) is not one of the config's "
                          f"models: {', '.join(cfg.models)}")
    out = Path(out)
    rows, inputs = [], {}
    metrics = list(cfg.attack_metrics)
    for model in cfg.models:  # the config's order, whatever the order of --watermarked
        if model not in watermarked:
            continue
        wm = load_mesh_as_given(watermarked[model])  # the file as the embedder wrote it
        inputs[model] = {"path": str(Path(watermarked[model]).resolve()), "sha256": wm.sha256,
                         "n_vertices": wm.n_vertices, "n_faces": wm.n_faces}
        for cell in model_cells(cfg, model, attack_points):
            cid = f"c{len(rows) + 1:05d}"
            row = {"id": cid, "model": model, "attack": cell.attack, "attack_family": cell.family,
                   "level": stable_json(cell.level), "trial": cell.trial, "attack_seed": cell.seed,
                   "n_vertices": wm.n_vertices, "n_faces": wm.n_faces}
            stage = "attack"
            try:
                attacked = apply_attack(cell.attack, wm, cell.seed, **cell.level)
                row["n_vertices_attacked"] = attacked.n_vertices
                stage = "write"
                path = save_mesh(attacked, out / "meshes" / f"{cid}.{mesh_format}")
                row["path"] = str(path.relative_to(out))
                stage = "metric"
                for name, value in metric_lib.measure(metrics, wm, attacked).items():
                    row[f"attack_{name}"] = value
                row["status"] = "ok"
            except Exception as exc:  # noqa: BLE001 - one bad cell never takes the set down
                row.update(status="error", error=f"{stage}: {_one_line(exc)}")
            rows.append(row)
            if progress is not None:
                progress(f"{cid} {model} {cell.attack} {row['level']} t{cell.trial}: {row['status']}")
    config = cfg.model_dump(mode="json")
    # the protocol a sweep of this config has (bench.sweep.protocol): the config's models (the
    # originals, by content), its attacks, keys and seeds, and the versions the attacks ran with
    models = {m: load_model(cfg_path.parent, m, f"{cfg_path}: models.{i}")[2] for i, m in enumerate(cfg.models)}
    proto = protocol(config, models, package_versions())
    atomic_write(out / "set.json", json.dumps({"config_file": str(cfg_path), "config": config, "models": models,
                                               "watermarked": inputs, "format": mesh_format, "protocol": proto,
                                               "protocol_sha256": fingerprint(proto)}, indent=2,
                                              sort_keys=True) + "\n")
    atomic_write(out / "index.csv", rows_to_csv(rows, INDEX_COLUMNS))
    return rows


def _read_csv(path: str | Path, what: str, required: tuple[str, ...]) -> list[dict]:
    try:
        with open(path, newline="") as fh:
            reader = csv.DictReader(fh)
            rows = list(reader)
            fields = reader.fieldnames or []
    except OSError as exc:
        raise MeshmarkError(f"{path}: cannot read {what}: {exc.strerror}") from None
    except (csv.Error, UnicodeDecodeError) as exc:
        raise MeshmarkError(f"{path}: {what} is not a readable CSV: {exc}") from None
    missing = [c for c in required if c not in fields]
    if missing:
        raise MeshmarkError(f"{path}: {what} has no column {', '.join(map(repr, missing))} (columns: {', '.join(fields)})")
    return rows


def parse_payload(text: str | None) -> list[int] | None:
    if text is None:
        return None
    text = text.strip()
    if not text or any(c not in "01" for c in text):
        raise MeshmarkError(f"--payload must be a string of 0 and 1, got {text[:40]!r}")
    return [int(c) for c in text]


def _detection_result(det: dict, payload: list[int] | None, threshold: float, where: str):
    from watermark.command import parse_bits, parse_rho

    bits_text = (det.get("bits") or "").strip()
    rho_text = (det.get("rho") or "").strip()
    if bits_text:
        if payload is None:
            raise MeshmarkError(f"{where}: detections carry bits; give the embedded payload with --payload")
        return score_bits(payload, parse_bits(bits_text, len(payload), where), threshold)
    if rho_text:
        try:
            rho = float(rho_text)
        except ValueError:
            raise MeshmarkError(f"{where}: rho {rho_text!r} is not a number") from None
        m_text = (det.get("n_watermarked") or "").strip()
        if m_text and not m_text.isdigit():
            raise MeshmarkError(f"{where}: n_watermarked {m_text!r} is not a non-negative integer")
        return score_rho(parse_rho(rho, where), threshold, int(m_text) if m_text else None)
    raise MeshmarkError(f"{where}: neither bits nor rho")


def score(index_csv: str | Path, detections_csv: str | Path, out: str | Path, payload: str | None = None,
          threshold: float = 0.5, method_label: str = "offline", key: int | None = None,
          plots: bool = True) -> list[dict]:
    """Step 3 (module docstring): ``results.csv``, its report and a manifest in ``out``."""
    index = _read_csv(index_csv, "attack-set index", ("id", "model", "attack", "level", "status"))
    dets = _read_csv(detections_csv, "detections", ("id",))
    if dets and "bits" not in dets[0] and "rho" not in dets[0]:
        raise MeshmarkError(f"{detections_csv}: detections need a 'bits' or a 'rho' column")
    bits = parse_payload(payload)
    by_id: dict[str, dict] = {}
    known = {r["id"] for r in index}
    for n, det in enumerate(dets, start=2):
        if det["id"] in by_id:
            raise MeshmarkError(f"{detections_csv}: line {n}: id {det['id']!r} appears twice")
        if det["id"] not in known:
            raise MeshmarkError(f"{detections_csv}: line {n}: id {det['id']!r} is not in {index_csv}")
        by_id[det["id"]] = det
    params = {"payload_bits": len(bits) if bits else 0, "threshold": threshold}
    rows = []
    for r in index:
        row = {"model": r["model"], "n_vertices": r.get("n_vertices"), "n_faces": r.get("n_faces"),
               "method": "offline", "method_label": method_label, "method_params": stable_json(params),
               "key": key, "attack": r["attack"], "attack_family": r.get("attack_family"), "level": r["level"],
               "trial": r.get("trial"), "attack_seed": r.get("attack_seed"), "hypothesis": "h1", "extract_key": key,
               "n_vertices_attacked": r.get("n_vertices_attacked")}
        row.update({c: r.get(c) for c in ("attack_mrms", "attack_hausdorff", "attack_msdm2", "attack_msdm")})
        if r["status"] != "ok":
            row.update(status="error", error=r.get("error") or "attack: failed")
        elif r["id"] not in by_id:
            row.update(status="error", error=f"score: no detection for id {r['id']} in {Path(detections_csv).name}")
        else:
            try:
                res = _detection_result(by_id[r["id"]], bits, threshold, f"{Path(detections_csv).name}: id {r['id']}")
                row.update(rho=res.rho, p_value=res.p_value, ber=res.ber, detected=res.detected,
                           n_watermarked=res.n_watermarked, status="ok")
            except MeshmarkError as exc:
                row.update(status="error", error=f"score: {exc}")
        rows.append({k: (None if v == "" else v) for k, v in row.items()})
    out = Path(out)
    attack_set = _attack_set_meta(index_csv)
    settings = [{"label": method_label, "method": "offline", "params": stable_json(params), "blind": None,
                 "payload": "multi-bit" if bits else "zero-bit", "payload_bits": len(bits) if bits else 0,
                 "capacity_unit": "symbols", "selfcheck": "none (offline)",
                 "origin": {"kind": "offline", "source": f"offline detections {Path(detections_csv).name}"}}]
    csv_text = rows_to_csv(rows, COLUMNS)
    atomic_write(out / "results.csv", csv_text)
    written = write_report(out / "results.csv", out, plots=plots, settings=settings)
    manifest = {"index": str(Path(index_csv).resolve()), "detections": str(Path(detections_csv).resolve()),
                "index_sha256": _sha(index_csv), "detections_sha256": _sha(detections_csv),
                "payload_bits": len(bits) if bits else 0, "threshold": threshold,
                "results_sha256": hashlib.sha256(csv_text.encode()).hexdigest(),
                "files": sorted(str(p.relative_to(out)) for p in written), "settings": settings}
    # the attack set's protocol (set.json): the leaderboard ranks these rows beside a sweep's of it
    manifest.update({k: attack_set[k] for k in ("protocol", "protocol_sha256", "models") if k in attack_set})
    atomic_write(out / "manifest.json", json.dumps(manifest, indent=2, sort_keys=True) + "\n")
    return rows


def _attack_set_meta(index_csv) -> dict:
    """The attack set's ``set.json`` beside its index ({} for a set written without one)."""
    try:
        meta = json.loads((Path(index_csv).parent / "set.json").read_text())
    except (OSError, ValueError):
        return {}
    return meta if isinstance(meta, dict) else {}


def _sha(path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def detections_csv(rows: list[dict]) -> str:
    """A detections CSV (``id`` and ``bits`` or ``rho``) from dicts: what a user's extractor writes."""
    cols = ["id"] + [c for c in ("bits", "rho", "n_watermarked") if any(c in r for r in rows)]
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(cols)
    w.writerows([[format_value(r.get(c)) for c in cols] for r in rows])
    return buf.getvalue()
