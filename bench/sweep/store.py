"""The cell store: every finished group-cell durable on disk as soon as it finishes (``docs/scaling.md``).

One small JSON file per finished cell, ``OUT/cells/<key[:2]>/<key>.json``, written atomically
(temporary file, fsync, rename). ``key`` is a SHA-256 over everything the cell's rows depend on
(``cell_key``), so a changed config parameter invalidates exactly the cells it affects, and a
cell file is either absent or complete. Rows are stored as their CSV text (``format_value``
of each column), so a resumed run writes the same CSV bytes as an uninterrupted one.

Error rows are stored too (for inspection), but a cell with any row whose status is not ``ok``
does not count as finished: a resumed run retries it.
"""
from __future__ import annotations

import hashlib
import json
import os
from functools import lru_cache
from pathlib import Path

from .results import LATER_COLUMNS, atomic_write, encode_rows
from .config import stable_json

STORE_FORMAT = 2  # 2: every cell file carries the SHA-256 of its rows


@lru_cache(maxsize=1)
def package_version() -> str:
    from importlib import metadata

    try:
        return metadata.version("meshmark")
    except metadata.PackageNotFoundError:  # pragma: no cover - running from a bare checkout
        return "unknown"


def group_key_parts(group, model_sha256: str, embed_metrics, attack_metrics, columns) -> dict:
    """What every cell of a group depends on (besides the cell itself)."""
    parts = {
        "format": STORE_FORMAT, "version": package_version(),
        "columns": [c for c in columns if c not in LATER_COLUMNS],
        "model": group.model, "model_sha256": model_sha256,
        "method": group.method, "method_label": group.method_label, "method_params": group.method_params,
        "calibrate": group.calibrate, "key": int(group.key),
        "null": {"wrong_keys": [int(k) for k in group.wrong_keys], "unwatermarked": group.null_unwatermarked,
                 "attack_metrics": group.null_metrics},
        "metrics": list(embed_metrics), "attack_metrics": list(attack_metrics),
    }
    if group.plugins:  # a plugin file's content (a changed file runs its cells again)
        parts["plugins"] = [p.fingerprint() for p in group.plugins]
    if getattr(group, "selfcheck", None) is not None:  # absent before issue 35: older cells keep their keys
        parts["selfcheck"] = group.selfcheck
    return parts


def group_hash(parts: dict) -> str:
    return hashlib.sha256(stable_json(parts).encode()).hexdigest()


def cell_key(group_parts_hash: str, cell) -> str:
    """SHA-256 of the group's dependencies (by their hash) and the cell's attack, level, trial, seed."""
    parts = {"group": group_parts_hash, "attack": cell.attack, "family": cell.family,
             "level": cell.level, "trial": int(cell.trial), "seed": int(cell.seed)}
    if getattr(cell, "calibrate", None) is not None:  # absent before issue 25: older cells keep their keys
        parts["calibrate"] = cell.calibrate
    if getattr(cell, "attacker_seed", None) is not None:
        parts["attacker_seed"] = int(cell.attacker_seed)
    return group_hash(parts)


def rows_ok(rows: list[dict]) -> bool:
    return all(r.get("status") == "ok" for r in rows)


class CellStore:
    """``root`` (``OUT/cells``): one JSON file per finished cell, named by its key."""

    def __init__(self, root: str | os.PathLike, columns):
        self.root = Path(root)
        self.columns = list(columns)
        # the columns of a cell stored before LATER_COLUMNS (still the same cell, ``get``)
        self.earlier_columns = [c for c in self.columns if c not in LATER_COLUMNS]

    def remove_stale_temporaries(self) -> int:
        """Delete the temporary files of writes cut short (a run killed mid-write); one run per folder."""
        n = 0
        for p in self.root.glob("*/.*.json.tmp*"):
            try:
                p.unlink()
                n += 1
            except OSError:
                pass
        return n

    def path(self, key: str) -> Path:
        return self.root / key[:2] / f"{key}.json"

    def exists(self, key: str) -> bool:
        return self.path(key).is_file()

    def put(self, key: str, rows: list[dict], meshes: list[str] | None = None) -> Path:
        """Write the cell's rows atomically (tmp + fsync + rename); returns the file's path.

        ``meshes``: the cell's saved meshes (``save_meshes``), relative to the output folder."""
        path = self.path(key)
        path.parent.mkdir(parents=True, exist_ok=True)
        encoded = encode_rows(rows, self.columns)
        doc = {"format": STORE_FORMAT, "key": key, "columns": self.columns,
               "rows": encoded, "ok": rows_ok(rows), "sha256": _rows_sha256(encoded)}
        if meshes is not None:
            doc["meshes"] = list(meshes)
        return atomic_write(path, json.dumps(doc, separators=(",", ":")))

    def get(self, key: str, need_meshes: bool = False) -> list[dict] | None:
        """The stored rows (column -> CSV text) of a finished, error-free cell, or None.

        A file that cannot be parsed, or whose rows do not match their SHA-256 (a disk that filled
        up, a crash mid-write on a filesystem without atomic rename, a hand edit), is reported in
        one warning line and counts as missing: the cell runs again and the file is replaced."""
        path = self.path(key)
        try:
            text = path.read_text()
        except FileNotFoundError:
            return None
        except (OSError, UnicodeDecodeError) as exc:
            return self._damaged(path, f"cannot be read ({getattr(exc, 'strerror', None) or exc})")
        try:
            doc = json.loads(text)
        except ValueError:
            return self._damaged(path, "is not valid JSON (truncated or garbled)")
        if not isinstance(doc, dict) or not isinstance(doc.get("rows"), list):
            return self._damaged(path, "is not a cell file")
        stored = doc.get("columns")
        if doc.get("format") != STORE_FORMAT or doc.get("key") != key or stored not in (self.columns,
                                                                                         self.earlier_columns):
            return None  # another version's file: not damaged, just not this cell
        if doc.get("sha256") != _rows_sha256(doc["rows"]):
            return self._damaged(path, "does not match its checksum")
        if not doc.get("ok"):
            return None
        if need_meshes:
            meshes = doc.get("meshes")
            if not meshes or not all((self.root.parent / p).is_file() for p in meshes):
                return None
        return [dict(dict.fromkeys(self.columns, ""), **dict(zip(stored, values))) for values in doc["rows"]]

    @staticmethod
    def _damaged(path: Path, why: str) -> None:
        import warnings

        warnings.warn(f"meshmark: warning: cell file {path} {why}; its cell runs again", StoreWarning, stacklevel=3)
        return None


class StoreWarning(UserWarning):
    """A damaged cell file (its cell runs again)."""


def _rows_sha256(encoded_rows) -> str:
    return hashlib.sha256(json.dumps(encoded_rows, separators=(",", ":")).encode()).hexdigest()


# -- one run per output folder ------------------------------------------------------------------------
LOCK_NAME = ".meshmark.lock"


class OutputLock:
    """``OUT/.meshmark.lock``, held (``fcntl.flock``, exclusive) while a run writes ``OUT``.

    A second run on the same folder fails at once with an error naming the process that holds it.
    The kernel releases the lock when its process dies, however it dies (``kill -9`` included), so
    a lock file left by a killed run is simply taken over; the file records who holds it (pid,
    host, start time, command) for the message."""

    def __init__(self, out: str | os.PathLike):
        self.path = Path(out) / LOCK_NAME
        self.fh = None
        self.took_over: str | None = None  # the previous holder's line, when its lock was left behind

    def __enter__(self) -> "OutputLock":
        import fcntl
        import socket
        import sys
        import time

        from watermark.errors import MeshmarkError

        fh = open(self.path, "a+")
        try:
            fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            fh.seek(0)
            holder = fh.read().strip() or "another process"
            fh.close()
            raise MeshmarkError(f"{self.path.parent}: another meshmark run is writing this folder ({holder}); "
                                f"wait for it to finish, or give another --out") from None
        fh.seek(0)
        previous = fh.read().strip()
        self.took_over = previous or None
        fh.seek(0)
        fh.truncate()
        fh.write(f"pid {os.getpid()} on {socket.gethostname()}, started {time.strftime('%Y-%m-%d %H:%M:%S')}: "
                 f"{' '.join(sys.argv)[:200]}\n")
        fh.flush()
        self.fh = fh
        return self

    def __exit__(self, *exc) -> None:
        if self.fh is not None:
            try:
                self.fh.truncate(0)
            finally:
                self.fh.close()  # closing releases the lock
                self.fh = None
