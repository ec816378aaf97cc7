"""Result files: the tidy CSV (written atomically), the manifest, and reading them back."""
from __future__ import annotations

import csv
import hashlib
import io
import json
import os
import platform
import re
import subprocess
from importlib import metadata
from pathlib import Path

#: The CSV columns, in order: the one place they are defined (README, "CSV columns").
COLUMNS = [
    "model", "n_vertices", "n_faces", "method", "method_label", "method_params", "key",
    "attack", "attack_family", "level", "trial", "attack_seed",
    "rho", "p_value", "ber", "detected", "n_watermarked",
    "embed_mrms", "embed_hausdorff", "embed_msdm2", "embed_msdm",
    "attack_mrms", "attack_hausdorff", "attack_msdm2", "attack_msdm", "n_vertices_attacked",
    "t_embed_s", "t_attack_s", "t_extract_s", "t_metrics_s", "status", "error",
    "hypothesis", "extract_key",
    "strength", "calib_target", "calib_reached", "calib_evaluations",
    "attack_strength", "attack_calib_target", "attack_calib_reached", "attack_calib_evaluations",
]
TIMING_COLUMNS = ("t_embed_s", "t_attack_s", "t_extract_s", "t_metrics_s")
#: Columns added after runs had stored cells (``bench.sweep.store``): a stored cell that lacks them is
#: still the same cell (they are left out of its key) and reads them as empty. Only columns that no
#: result depends on belong here (timings); a new measured column must run every cell again.
LATER_COLUMNS = ("t_metrics_s",)


PACKAGES = ("meshmark", "numpy", "scipy", "pymeshlab", "trimesh", "pandas", "matplotlib",
            "fast-simplification", "libigl", "DracoPy", "pydantic", "PyYAML")


def format_value(v) -> str:
    """CSV cell text: repr for floats (shortest exact round trip), '' for missing."""
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v)
    return str(v)


def safe_name(text, limit: int = 40) -> str:
    """A file-name part from a name a config or a CSV chose (model, label, attack, family): only
    ``[A-Za-z0-9._-]``, no leading dot (nothing hidden, no ``..``), at most ``limit`` characters.
    When anything had to change, 8 hex digits of the name's hash follow, so two names never share
    a file. A path separator, NUL, ``..`` or a 10 000-character label never leaves the folder."""
    text = str(text)
    clean = re.sub(r"[^A-Za-z0-9._-]+", "_", text).lstrip("._")
    if clean == text and 0 < len(clean) <= limit:
        return clean
    tag = hashlib.sha256(text.encode("utf-8", "surrogatepass")).hexdigest()[:8]
    return f"{clean[:limit].rstrip('._') or 'x'}-{tag}"


def atomic_write(path: str | os.PathLike, data: str | bytes, mode: int | None = None) -> Path:
    """Write ``data`` to ``path`` through a temporary file, fsync and a rename: never half a file.

    The target holds its old content or the new one, whatever fails (a crash, a full disk).
    ``mode`` (e.g. 0o600 for a record holding the stego-key) is set before anything is written.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    binary = isinstance(data, bytes)
    try:
        with open(tmp, "wb" if binary else "w", **({} if binary else {"newline": ""})) as fh:
            if mode is not None:
                os.chmod(tmp, mode)
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except OSError as exc:  # name the file the write was for (a full disk says nothing else)
        if exc.filename is None:
            raise OSError(exc.errno, exc.strerror or str(exc), str(path)) from None
        raise
    finally:
        if tmp.exists():
            tmp.unlink()
    return path


atomic_write_text = atomic_write


def encode_rows(rows: list[dict], columns=COLUMNS) -> list[list[str]]:
    """Every row as its CSV cells' text (``format_value`` of each column)."""
    return [[format_value(r.get(c)) for c in columns] for r in rows]


def rows_to_csv(rows: list[dict], columns=COLUMNS) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(columns)
    w.writerows(encode_rows(rows, columns))
    return buf.getvalue()


def write_csv(rows: list[dict], path: Path) -> None:
    atomic_write_text(path, rows_to_csv(rows))


def write_record(path: str | os.PathLike, record: dict) -> Path:
    """A method's record as JSON: it holds the stego-key and payload, so owner-only permissions
    (0600), written atomically."""
    from .config import stable_json

    return atomic_write(path, json.dumps(json.loads(stable_json(record)), indent=1) + "\n", mode=0o600)


def read_record(path: str | os.PathLike) -> dict:
    """A record written by :func:`write_record` (``meshmark extract --record``)."""
    from watermark.errors import MeshmarkError

    try:
        with open(path) as fh:
            rec = json.load(fh)
    except OSError as exc:
        raise MeshmarkError(f"{path}: cannot read record: {exc.strerror}") from None
    except json.JSONDecodeError as exc:
        raise MeshmarkError(f"{path}: record is not valid JSON: {exc.msg} (line {exc.lineno})") from None
    if not isinstance(rec, dict) or "method" not in rec:
        raise MeshmarkError(f"{path}: not a meshmark record (no 'method')")
    return rec


def git_revision() -> str | None:
    here = Path(__file__).resolve().parent
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], cwd=here, capture_output=True, text=True, timeout=5)
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=here,
                               capture_output=True, text=True, timeout=5)
    except (OSError, subprocess.SubprocessError):
        return None
    if out.returncode != 0:
        return None
    return out.stdout.strip() + ("-dirty" if dirty.stdout.strip() else "")


def package_versions() -> dict[str, str | None]:
    out = {}
    for p in PACKAGES:
        try:
            out[p] = metadata.version(p)
        except metadata.PackageNotFoundError:
            out[p] = None
    return out


def write_manifest(path: Path, config: dict, config_text: str, config_path: Path, models: dict, summary: dict,
                   report: dict | None = None, execution: dict | None = None, settings: list | None = None) -> None:
    """``manifest.json``: the config, models, versions, summary, the protocol and its fingerprint
    (``bench.sweep.protocol``: what two runs must share to be compared), ``execution`` (what ran:
    engine, scheduler, workers, threads), ``settings`` (what each method setting declares:
    ``bench.sweep.declared``) and, with ``report``, what the report was made from
    (``meshmark run`` skips a report that is still current)."""
    from .protocol import fingerprint, protocol

    packages = package_versions()
    proto = protocol(config, models, packages)
    manifest = {
        "config_file": str(config_path),
        "config_sha256": hashlib.sha256(config_text.encode()).hexdigest(),
        "config": config,
        "models": models,
        "git_revision": git_revision(),
        "python": platform.python_version(),
        "platform": platform.platform(),
        "packages": packages,
        "summary": summary,
        "protocol": proto,
        "protocol_sha256": fingerprint(proto),
    }
    if execution is not None:
        manifest["execution"] = execution
    if settings is not None:
        manifest["settings"] = settings
    if report is not None:
        manifest["report"] = report
    atomic_write_text(path, json.dumps(manifest, indent=2, sort_keys=True) + "\n")


def read_manifest(path: Path) -> dict | None:
    """A run's ``manifest.json`` as a dict; None when there is no such file; a one-line
    ``MeshmarkError`` when it is not a JSON object."""
    from watermark.errors import MeshmarkError

    path = Path(path)
    if not path.is_file():
        return None
    try:
        manifest = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise MeshmarkError(f"{path}: cannot read the manifest: {exc}") from None
    if not isinstance(manifest, dict):
        raise MeshmarkError(f"{path}: not a meshmark manifest (not a JSON object)")
    return manifest


def read_results(path: Path):
    import pandas as pd

    from watermark.errors import MeshmarkError

    try:
        df = pd.read_csv(path, keep_default_na=True)
    except (OSError, ValueError) as exc:
        raise MeshmarkError(f"{path}: cannot read results CSV: {exc}") from None
    missing = [c for c in ("model", "method_label", "attack", "level", "rho", "status") if c not in df.columns]
    if missing:
        raise MeshmarkError(f"{path}: not a meshmark results CSV (missing columns {', '.join(missing)})")
    return df
