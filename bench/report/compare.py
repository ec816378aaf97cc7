"""Compare two results CSVs cell by cell: ``meshmark compare BASELINE.csv NEW.csv``.

A cell is identified by (model, method, method_params, key, attack, level, trial), and, when the
files carry null-hypothesis rows, by (hypothesis, extract_key) too (a file without those columns
holds h1 rows extracted with their own key). Only rho and BER are compared; timings, distortion
metrics and p-values are not (a p-value follows rho, timings never repeat).

Outcome of each baseline cell:

- ``match``: in both files, status ok in both, |rho_new - rho_base| <= rho_tol and the same for BER
  (two empty values are equal; one empty and one number is a change);
- ``changed``: rho or BER moved beyond its tolerance (fails);
- ``missing``: not in the new file (fails);
- ``error``: in the new file with a status other than ok (fails);
- ``recovered``: an error in the baseline, ok now (reported, does not fail);

and cells only in the new file are ``new`` (reported, do not fail).

A method that gains a parameter writes it into every row's method_params, which changes every
cell's identity: a baseline cell without an exact match is paired with the one new cell that is
the same but for method_params and whose parameters include every baseline parameter with its
value (the added ones are named in the report). A parameter whose value changed, or one that was
removed, leaves the cell missing.

Exit status of the command: 0 when nothing fails, 1 when a cell changed, went missing or errored,
2 when a file cannot be read as a results CSV (missing, not CSV, no identity columns, the same
cell twice).
"""
from __future__ import annotations

import csv
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

from watermark.errors import MeshmarkError

IDENTITY = ("model", "method", "method_params", "key", "attack", "level", "trial")
NULL_IDENTITY = ("hypothesis", "extract_key")
VALUES = ("rho", "ber")
FAILING = ("changed", "missing", "error")
KINDS = FAILING + ("recovered", "new")
WORDS = {"changed": "changed", "missing": "missing", "error": "errored"}


@dataclass
class Row:
    ident: tuple
    status: str
    rho: float
    ber: float
    error: str
    label: str  # method_label, for the table only


@dataclass
class Diff:
    kind: str
    ident: tuple
    base: Row | None
    new: Row | None
    why: str = ""


@dataclass
class Report:
    baseline: str
    new: str
    rho_tol: float
    ber_tol: float
    n_baseline: int
    n_new: int
    n_match: int
    diffs: list[Diff] = field(default_factory=list)
    n_match_added: int = 0  # matches paired across method parameters added since the baseline
    added_params: set = field(default_factory=set)

    @property
    def counts(self) -> dict[str, int]:
        c = {k: 0 for k in KINDS}
        for d in self.diffs:
            c[d.kind] += 1
        return c

    @property
    def ok(self) -> bool:
        return not any(d.kind in FAILING for d in self.diffs)

    def format(self, max_rows: int = 200) -> str:
        c = self.counts
        lines = [
            f"baseline {self.baseline}: {self.n_baseline} cells; new {self.new}: {self.n_new} cells",
            f"tolerances: rho {self.rho_tol:g}, BER {self.ber_tol:g} (timings not compared)",
            f"{self.n_match} match, {c['changed']} changed, {c['missing']} missing, {c['error']} errored, "
            f"{c['recovered']} recovered, {c['new']} new",
        ]
        if self.added_params:
            lines.append(f"cells paired across method parameters added since the baseline "
                         f"({', '.join(sorted(self.added_params))}): {self.n_match_added} of them match")
        if self.diffs:
            lines.append("")
            lines += _table(sorted(self.diffs, key=lambda d: KINDS.index(d.kind)), max_rows)
        lines.append("")
        lines.append("OK: every baseline cell matches" if self.ok else "FAIL: "
                     + ", ".join(f"{c[k]} {WORDS[k]}" for k in FAILING if c[k]))
        return "\n".join(lines)


def _num(text: str) -> float:
    text = (text or "").strip()
    if text == "":
        return math.nan
    try:
        return float(text)
    except ValueError:
        return math.nan


def _canonical(column: str, text: str) -> str:
    """Identity text that does not depend on how a writer spelled it (JSON spacing, 3 vs 3.0)."""
    text = (text or "").strip()
    if column in ("method_params", "level") and text:
        try:
            return json.dumps(json.loads(text), sort_keys=True, separators=(",", ":"))
        except ValueError:
            return text
    if column in ("key", "trial", "extract_key") and text:
        try:
            return str(int(text))
        except ValueError:
            pass
        try:
            f = float(text)  # "3.0" from a writer that made the column float
            if f == int(f) and abs(f) < 2**53:
                return str(int(f))
        except (ValueError, OverflowError):
            pass
    return text


def read_cells(path: str | Path) -> dict[tuple, Row]:
    """The cells of a results CSV by identity; :class:`MeshmarkError` when it is not one."""
    path = Path(path)
    try:
        with open(path, newline="", encoding="utf-8") as fh:
            reader = csv.DictReader(fh)
            columns = reader.fieldnames or []
            missing = [c for c in IDENTITY + VALUES + ("status",) if c not in columns]
            if missing:
                raise MeshmarkError(f"{path}: not a meshmark results CSV (missing columns {', '.join(missing)})")
            has_null = all(c in columns for c in NULL_IDENTITY)
            cells: dict[tuple, Row] = {}
            for line, rec in enumerate(reader, start=2):
                if None in rec:  # more fields than the header
                    raise MeshmarkError(f"{path}: line {line} has more fields than the header")
                ident = tuple(_canonical(c, rec.get(c)) for c in IDENTITY)
                hyp = (rec.get("hypothesis") or "").strip() if has_null else ""
                xkey = _canonical("extract_key", rec.get("extract_key")) if has_null else ""
                ident += (hyp or "h1", xkey or ident[IDENTITY.index("key")])
                if ident in cells:
                    raise MeshmarkError(f"{path}: line {line} repeats the cell {_describe(ident)}")
                cells[ident] = Row(ident, (rec.get("status") or "").strip(), _num(rec.get("rho")),
                                   _num(rec.get("ber")), (rec.get("error") or "").strip(),
                                   (rec.get("method_label") or "").strip())
    except OSError as exc:
        raise MeshmarkError(f"{path}: cannot read results CSV: {exc.strerror or exc}") from None
    except (UnicodeDecodeError, csv.Error) as exc:
        raise MeshmarkError(f"{path}: cannot read results CSV: {exc}") from None
    return cells


def _moved(a: float, b: float, tol: float) -> bool:
    if math.isnan(a) and math.isnan(b):
        return False
    if math.isnan(a) or math.isnan(b):
        return True
    return abs(b - a) > tol


def _params(ident: tuple) -> dict | None:
    try:
        p = json.loads(ident[IDENTITY.index("method_params")] or "{}")
    except ValueError:
        return None
    return p if isinstance(p, dict) else None


def _pair_added_params(base: dict[tuple, Row], new: dict[tuple, Row]) -> dict[tuple, tuple]:
    """Baseline identity -> new identity, for cells that differ only by method parameters added since.

    A method that gains a parameter writes it (with its default) into every row's method_params,
    so every cell's identity changes although nothing else did. A baseline cell that has no exact
    match is paired with the one new cell (itself unmatched) whose identity is the same but for
    method_params, and whose parameters hold every baseline parameter with the same value.
    """
    i = IDENTITY.index("method_params")
    rest = lambda ident: ident[:i] + ident[i + 1:]  # noqa: E731
    spare: dict[tuple, list[tuple]] = {}
    for ident in new:
        if ident not in base:
            spare.setdefault(rest(ident), []).append(ident)
    pairs, used = {}, set()
    for ident in base:
        if ident in new or rest(ident) not in spare:
            continue
        old = _params(ident)
        if old is None:
            continue
        cands = [c for c in spare[rest(ident)] if c not in used and (p := _params(c)) is not None
                 and all(k in p and p[k] == v for k, v in old.items())]
        if len(cands) == 1:
            pairs[ident] = cands[0]
            used.add(cands[0])
    return pairs


def compare_cells(base: dict[tuple, Row], new: dict[tuple, Row], rho_tol: float = 0.02,
                  ber_tol: float = 0.02, names: tuple[str, str] = ("baseline", "new")) -> Report:
    report = Report(names[0], names[1], rho_tol, ber_tol, len(base), len(new), 0)
    pairs = _pair_added_params(base, new)
    for ident, b in base.items():
        n = new.get(ident)
        note = ""
        if n is None and ident in pairs:
            n = new[pairs[ident]]
            added = sorted(set(_params(pairs[ident])) - set(_params(ident)))
            report.added_params.update(added)
            note = f" (method parameters added since the baseline: {', '.join(added)})"
        if n is None:
            report.diffs.append(Diff("missing", ident, b, None, "not in the new results"))
        elif n.status != "ok":
            report.diffs.append(Diff("error", ident, b, n, (n.error or f"status {n.status or '(empty)'}") + note))
        elif b.status != "ok":
            report.diffs.append(Diff("recovered", ident, b, n, f"baseline: {b.error or b.status}{note}"))
        else:
            why = [f"{v} moved by more than {tol:g}" for v, tol in (("rho", rho_tol), ("ber", ber_tol))
                   if _moved(getattr(b, v), getattr(n, v), tol)]
            if why:
                report.diffs.append(Diff("changed", ident, b, n, "; ".join(why) + note))
            else:
                report.n_match += 1
                report.n_match_added += bool(note)
    paired = set(pairs.values())
    for ident, n in new.items():
        if ident not in base and ident not in paired:
            report.diffs.append(Diff("new", ident, None, n, "" if n.status == "ok" else (n.error or n.status)))
    return report


def compare_files(baseline: str | Path, new: str | Path, rho_tol: float = 0.02, ber_tol: float = 0.02) -> Report:
    if not (rho_tol >= 0 and ber_tol >= 0):
        raise MeshmarkError("tolerances must be >= 0")
    return compare_cells(read_cells(baseline), read_cells(new), rho_tol, ber_tol, (str(baseline), str(new)))


def _describe(ident: tuple) -> str:
    d = dict(zip(IDENTITY + NULL_IDENTITY, ident))
    s = f"{d['model']} {d['method']} {d['method_params']} key {d['key']} {d['attack']} {d['level']} trial {d['trial']}"
    if d["hypothesis"] != "h1" or d["extract_key"] != d["key"]:
        s += f" {d['hypothesis']} extract_key {d['extract_key']}"
    return s


def _fmt(v: float | None) -> str:
    if v is None:
        return "-"
    return "" if math.isnan(v) else f"{v:.4f}"


def _delta(a: float | None, b: float | None) -> str:
    if a is None or b is None or math.isnan(a) or math.isnan(b):
        return ""
    return f"{b - a:+.4f}"


def _table(diffs: list[Diff], max_rows: int) -> list[str]:
    head = ["outcome", "model", "method", "params", "key", "attack", "level", "trial", "hyp",
            "rho base", "rho new", "d rho", "BER base", "BER new", "d BER", "note"]
    rows = []
    for d in diffs[:max_rows]:
        i = dict(zip(IDENTITY + NULL_IDENTITY, d.ident))
        hyp = i["hypothesis"] + ("" if i["extract_key"] == i["key"] else f"@{i['extract_key']}")
        b_rho, n_rho = (d.base.rho if d.base else None), (d.new.rho if d.new else None)
        b_ber, n_ber = (d.base.ber if d.base else None), (d.new.ber if d.new else None)
        label = (d.base or d.new).label
        method = i["method"] + (f" ({label})" if label and label != i["method"] else "")
        rows.append([d.kind, i["model"], method, i["method_params"], i["key"], i["attack"], i["level"],
                     i["trial"], hyp, _fmt(b_rho), _fmt(n_rho), _delta(b_rho, n_rho),
                     _fmt(b_ber), _fmt(n_ber), _delta(b_ber, n_ber), d.why[:120]])
    widths = [max(len(str(r[k])) for r in rows + [head]) for k in range(len(head))]
    out = ["  ".join(str(c).ljust(w) for c, w in zip(r, widths)).rstrip() for r in [head] + rows]
    if len(diffs) > max_rows:
        out.append(f"... and {len(diffs) - max_rows} more")
    return out
