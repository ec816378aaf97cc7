"""What each method setting of a run declares, recorded in ``manifest.json`` (issue 35).

A run knows its methods (it imported them); the report and the leaderboard that read the run
later may not (a config's ``plugins:`` file is not in their registry, a package not installed).
So the run writes, per method setting (``settings`` in the manifest, one entry per method label
and validated parameters):

- ``blind`` (``Method.is_blind``), ``payload`` (``zero-bit`` / ``multi-bit``, from
  ``Method.payload_bits``) and ``payload_bits``;
- ``capacity_unit``: what the method's ``n_watermarked`` counts (``Method.capacity_unit``);
- ``selfcheck``: the embedding's read-back criterion the setting ran under (the entry's
  ``selfcheck:`` or the method's declared one, ``watermark.selfcheck``), and ``selfcheck_p_max``
  for ``detect``;
- ``origin``: where the method came from (``watermark.plugins``: built-in, a package's name and
  version, a plugin file with its SHA-256, a module).

:func:`attach` puts them on the result rows as columns (:data:`COLUMNS`: ``declared_blind``,
``capacity_unit``, ``selfcheck``, ``origin`` and ``declared``, the phrase of :func:`describe`) for
``bench.report``; a manifest written before them has no
``settings`` and the columns stay empty (the report then falls back to the registry).
"""
from __future__ import annotations

import sys

from watermark.selfcheck import criterion_of

from .config import stable_json

#: the columns :func:`attach` adds to result rows
COLUMNS = ("declared_blind", "capacity_unit", "selfcheck", "origin", "declared")


def origin_of(name: str) -> dict:
    """Where the registered method ``name`` comes from: ``kind`` (built-in, package, plugin file,
    module), ``source`` (``watermark.plugins.Origin``), ``entry`` and, for a plugin file, its
    ``sha256``."""
    from watermark.base import ORIGINS

    o = ORIGINS.get(name)
    if o is None:
        return {"kind": "unknown", "source": "?"}
    out = {"source": o.source, "entry": o.entry}
    if o.source == "built-in":
        out["kind"] = "built-in"
    elif o.source.startswith("plugin "):
        out["kind"] = "plugin file"
        sha = getattr(sys.modules.get(o.entry), "__meshmark_sha256__", None)
        if sha:
            out["sha256"] = sha
    elif o.source.startswith("module "):
        out["kind"] = "module"
    else:
        out["kind"] = "package"
    return out


def properties(method, label: str, params: dict, selfcheck: str | None = None) -> dict:
    """The declared properties of one setting (module docstring); ``params`` validated."""
    criterion, p_max = criterion_of(method, selfcheck)
    bits = method.payload_bits(params)
    out = {"label": label, "method": method.name, "params": stable_json(params), "blind": method.is_blind(params),
           "payload": "multi-bit" if bits else "zero-bit", "payload_bits": bits,
           "capacity_unit": method.capacity_unit, "selfcheck": criterion, "origin": origin_of(method.name)}
    if criterion == "detect":
        out["selfcheck_p_max"] = p_max
    return out


def plan_settings(plan) -> list[dict]:
    """One entry per method label and parameters of ``plan`` (``bench.sweep.runner.Plan``), in plan order."""
    from watermark.base import get_method

    out, seen = [], set()
    for g in plan.groups:
        ident = (g.method_label, stable_json(g.method_params))
        if ident not in seen:
            seen.add(ident)
            out.append(properties(get_method(g.method), g.method_label, g.method_params, g.selfcheck))
    return out


def describe_origin(origin: dict | None) -> str:
    if not isinstance(origin, dict):
        return ""
    if origin.get("kind") == "plugin file":
        name = str(origin.get("source", ""))[len("plugin "):].replace("\\", "/").rsplit("/", 1)[-1]
        sha = origin.get("sha256")
        return f"plugin file {name}" + (f" (SHA-256 {sha[:12]}...)" if sha else "")
    return str(origin.get("source", ""))


def describe(props: dict) -> str:
    """'blind, zero-bit, capacity in vertices, self-check detect (p < 0.001), built-in'."""
    if not props:
        return ""
    check = props.get("selfcheck", "")
    if check == "detect" and props.get("selfcheck_p_max") is not None:
        check += f" (p < {props['selfcheck_p_max']:g})"
    parts = [{True: "blind", False: "non-blind"}.get(props.get("blind"), "blindness unknown"),
             props.get("payload", ""), f"capacity in {props['capacity_unit']}" if props.get("capacity_unit") else "",
             f"self-check {check}" if check else "", describe_origin(props.get("origin"))]
    return ", ".join(p for p in parts if p)


def by_setting(settings) -> dict:
    """(label, params JSON) -> properties, and label -> properties when the label has one setting."""
    out: dict = {}
    labels: dict = {}
    for s in settings if isinstance(settings, list) else []:
        if isinstance(s, dict) and "label" in s:
            out[(s["label"], s.get("params"))] = s
            labels.setdefault(s["label"], []).append(s)
    out.update({lb: v[0] for lb, v in labels.items() if len(v) == 1})
    return out


def attach(df, settings):
    """``df`` (result rows) with the :data:`COLUMNS` of each row's setting from a manifest's
    ``settings`` (None where the manifest does not know the setting). A copy."""
    table = by_setting(settings)
    d = df.copy()
    params = d["method_params"] if "method_params" in d else [None] * len(d)
    found = [table.get((lb, p)) or table.get(lb) for lb, p in zip(d["method_label"], params)]
    d["declared_blind"] = [None if f is None or not isinstance(f.get("blind"), bool) else ("yes" if f["blind"] else "no")
                           for f in found]
    d["capacity_unit"] = [None if f is None else f.get("capacity_unit") for f in found]
    d["selfcheck"] = [None if f is None else f.get("selfcheck") for f in found]
    d["origin"] = [None if f is None else describe_origin(f.get("origin")) for f in found]
    d["declared"] = [None if f is None else describe(f) for f in found]
    return d


def manifest_settings(manifest: dict | None) -> list[dict]:
    """The manifest's ``settings`` ([] for a manifest written before them, or none)."""
    s = (manifest or {}).get("settings")
    return s if isinstance(s, list) else []
