"""Conformance of a watermarking method before it is ranked (issue 35): ``meshmark check`` and the
pre-flight of ``meshmark run``.

:func:`check_method` embeds the method on the built-in meshes and runs the checks of
``bench.conformance.checks``, each pass / warn / fail (or skip, when the method does not claim
what is checked) with a one-line detail; a fail is a broken contract (``meshmark check`` exits 1).
In order: ``embed`` (it embeds on the first model), ``determinism`` (same key, same bytes, twice
here and in a second process), ``key dependence``, ``record contract``, ``read-back`` (the
sweep's self-check under the method's declared criterion), ``invariance`` (reorder, similarity,
float32), ``false positives`` (unwatermarked meshes, clean and noisy), ``calibration`` (the
strength parameter grows the distortion), ``smallest mesh``, ``network`` (no connection during
any of it) and ``time and memory`` (the smallest and the largest model). ``docs/submitting.md``
explains each and its thresholds.

:func:`preflight` is the cheap part (``embed``, ``determinism`` in this process, ``record
contract``, ``key dependence``) for every method setting of a sweep plan whose method is not
built-in, on the plan's smallest model; ``bench.api.run`` calls it before the sweep starts. A fail
of a check whose failure makes the rows meaningless (:data:`STOPS_THE_RUN`: ``determinism``, the
``record contract``) stops the run with one line naming the method and the check; a method whose
detection does not depend on its key still runs, with a warning line, because the null rows
measure exactly that and the leaderboard flags it (issue 35: "a keyless method is flagged on the
page"). Built-in methods are not checked (their tests do), so their results and cost do not change.
"""
from __future__ import annotations

import json
import tempfile
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path

from watermark.base import ORIGINS, get_method, json_default
from watermark.errors import ConformanceError, MeshmarkError
from watermark.mesh import load_mesh
from watermark.plugins import ensure_plugins, plugin_sources

from .checks import (FAIL, PASS, SKIP, WARN, Check, Subject, check_calibration, check_cost, check_determinism,
                     check_false_positives, check_invariance, check_key_dependence, check_readback,
                     check_record_contract, check_smallest_mesh, one_line)
from .probes import no_network, second_process_answer, start_second_process

__all__ = ["Check", "Conformance", "ConformanceWarning", "DEFAULT_MODELS", "STOPS_THE_RUN", "check_method", "preflight"]

#: the meshes of ``meshmark check`` without ``--model``: the first is the one every check embeds in
DEFAULT_MODELS = ("pymeshlab:bunny", "pymeshlab:cow", "pymeshlab:bone", "pymeshlab:airplane")
#: the check's stego-key: large, so that a copy of it elsewhere in the record is not found by chance
KEY = 2718281828
ORDER = ("embed", "determinism", "key dependence", "record contract", "read-back", "invariance",
         "false positives", "calibration", "smallest mesh", "network", "time and memory")


@dataclass
class Conformance:
    """The verdict of :func:`check_method`: one :class:`Check` per row of ``ORDER``."""

    method: str
    origin: str
    params: dict
    models: list[tuple[str, int]]
    checks: list[Check] = field(default_factory=list)
    elapsed_s: float = 0.0

    @property
    def verdict(self) -> str:
        statuses = {c.status for c in self.checks}
        return FAIL if FAIL in statuses else WARN if WARN in statuses else PASS

    @property
    def ok(self) -> bool:
        return self.verdict != FAIL

    def check(self, name: str) -> Check:
        return next(c for c in self.checks if c.name == name)

    def to_dict(self) -> dict:
        return {"method": self.method, "origin": self.origin, "params": self.params,
                "models": [{"name": n, "n_vertices": v} for n, v in self.models], "key": KEY,
                "verdict": self.verdict, "elapsed_s": round(self.elapsed_s, 3),
                "checks": [c.to_dict() for c in self.checks]}

    def table(self) -> str:
        """The verdict as a fixed-width text table."""
        models = ", ".join(f"{n} ({v} vertices)" for n, v in self.models)
        params = f" {json.dumps(self.params, default=json_default)}" if self.params else ""
        width = max(len(c.name) for c in self.checks)
        lines = [f"meshmark check {self.method}{params} ({self.origin}), key {KEY}, on {models}",
                 f"{'check':<{width}}  verdict  detail"]
        lines += [f"{c.name:<{width}}  {c.status:<7}  {c.detail}" for c in self.checks]
        counts = {s: sum(c.status == s for c in self.checks) for s in (FAIL, WARN)}
        lines.append(f"verdict: {self.verdict} ({counts[FAIL]} fail, {counts[WARN]} warn; {self.elapsed_s:.0f} s)")
        return "\n".join(lines)


def _guarded(name: str, fn, *args) -> Check:
    """``fn(*args)``, or a fail naming what the method raised while it was checked."""
    try:
        return fn(*args)
    except Exception as exc:  # noqa: BLE001 - a method that raises under a check fails it
        return Check(name, FAIL, f"the method raised during the check: {one_line(exc)}")


def _embed_first(s: Subject) -> Check:
    t0 = time.perf_counter()
    s.marked, s.record = s.embed(s.mesh)
    s.t_embed_s = time.perf_counter() - t0
    s.extract(s.marked, s.record, s.mesh)
    moved = (int((s.marked.vertices != s.mesh.vertices).any(axis=1).sum())
             if s.marked.vertices.shape == s.mesh.vertices.shape else None)
    what = f"{moved} of {s.mesh.n_vertices} vertices moved" if moved is not None else \
        f"{s.marked.n_vertices} vertices from {s.mesh.n_vertices}"
    return Check("embed", PASS, f"embeds in {s.mesh.name} ({what}; {s.t_embed_s:.2f} s, the first call)")


def cheap_checks(s: Subject, determinism: bool = True) -> list[Check]:
    """``embed``, ``determinism`` in this process (unless not ``determinism``: :func:`check_method`
    runs it once the second process has answered), ``record contract``, ``key dependence``."""
    first = _guarded("embed", _embed_first, s)
    if s.marked is None:
        return [first]
    rest = [_guarded("record contract", check_record_contract, s), _guarded("key dependence", check_key_dependence, s)]
    return [first, *([_guarded("determinism", check_determinism, s)] if determinism else []), *rest]


def check_method(method: str, params: dict | None = None, models: list[str] | None = None,
                 plugins: list[str] | tuple = (), calibrate_param: str = "alpha",
                 selfcheck: str | None = None) -> Conformance:
    """The conformance verdict of ``method`` with ``params`` (module docstring). ``models``: mesh
    paths or built-in names (default ``DEFAULT_MODELS``; the first is the one every check embeds in);
    ``plugins``: modules or ``.py`` files to import first (as ``--plugin``), also in the second
    process; ``calibrate_param``: the parameter a config would calibrate; ``selfcheck``: the read-back
    criterion as a config's ``selfcheck:`` would set it (None: the method's declared one). A user error (unknown
    method, model or parameter) raises a ``MeshmarkError``; whatever the method does is a row."""
    t_start = time.perf_counter()
    sources = plugin_sources(list(plugins), Path.cwd(), where="--plugin")
    ensure_plugins(sources, where="--plugin")
    m = get_method(method)
    params = dict(params or {})
    m.validate(params)
    meshes = [load_mesh(x) for x in (models or DEFAULT_MODELS)]
    out = Conformance(m.name, str(ORIGINS.get(m.name, "?")), params, [(x.name, x.n_vertices) for x in meshes])
    s = Subject(m, params, KEY, meshes[0], selfcheck=selfcheck)
    s.criterion  # an unknown criterion is a user error, before any work
    attempts: list[str] = []
    rows: dict[str, Check] = {}
    with tempfile.TemporaryDirectory(prefix="meshmark-check-") as tmp:
        proc = start_second_process(Path(tmp), s.mesh, m.name, KEY, params, sources)
        try:
            with no_network(attempts):
                for c in cheap_checks(s, determinism=False):
                    rows[c.name] = c
                if s.marked is not None:
                    rows["read-back"] = _guarded("read-back", check_readback, s)
                    rows["invariance"] = _guarded("invariance", check_invariance, s)
                    rows["false positives"] = _guarded("false positives", check_false_positives, s, meshes)
                    rows["calibration"] = _guarded("calibration", check_calibration, s, calibrate_param)
                    rows["smallest mesh"] = _guarded("smallest mesh", check_smallest_mesh, s)
            answer = second_process_answer(proc)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.communicate()
    if s.marked is not None:
        with no_network(attempts):
            rows["determinism"] = _guarded("determinism", check_determinism, s, answer)
            rows["time and memory"] = _guarded("time and memory", check_cost, s, meshes)
        rows["network"] = (Check("network", FAIL, f"{len(attempts)} network access(es) during the checks: "
                                 f"{'; '.join(attempts[:3])}: a method runs offline") if attempts else
                           Check("network", PASS, "no connection or name lookup during embedding and extraction"))
    out.checks = [rows.get(name) or Check(name, SKIP, "not run: the method does not embed in the first model")
                  for name in ORDER]
    out.elapsed_s = time.perf_counter() - t_start
    return out


#: the cheap checks whose failure stops ``meshmark run`` before the sweep (the others warn)
STOPS_THE_RUN = ("determinism", "record contract")


class ConformanceWarning(UserWarning):
    """A cheap check failed that does not stop the run (``preflight``): the rows will show it."""


def preflight(plan, log=None) -> None:
    """The cheap checks (module docstring) of every method setting of ``plan`` (``bench.sweep.runner.Plan``)
    whose method is not built-in, on the plan's smallest model with the setting's parameters;
    raise :class:`ConformanceError` on the first fail. ``log(line)`` gets one line per setting."""
    from bench.sweep.runner import _model  # the plan's meshes, already loaded

    seen = set()
    for g in plan.groups:
        ident = (g.method, json.dumps(g.method_params, sort_keys=True, default=json_default))
        if ident in seen:
            continue
        seen.add(ident)
        ensure_plugins(g.plugins)
        method = get_method(g.method)
        if str(ORIGINS.get(method.name, "")) == "built-in":
            continue
        paths = [x.model_path for x in plan.groups if (x.method, x.method_params) == (g.method, g.method_params)]
        mesh = min((_model(p) for p in dict.fromkeys(paths)), key=lambda x: x.n_vertices)
        s = Subject(method, dict(g.method_params), KEY, mesh,  # KEY: a value no parameter holds by chance
                    selfcheck=getattr(g, "selfcheck", None))
        checks = cheap_checks(s)
        failed = next((c for c in checks if c.status == FAIL and c.name in STOPS_THE_RUN), None)
        if failed is not None:
            raise ConformanceError(f"method {g.method_label} ({ORIGINS.get(method.name)}): check {failed.name!r} failed "
                                   f"on {mesh.name}: {failed.detail} (meshmark check {g.method} for the full verdict)")
        for c in checks:
            if c.status == FAIL and c.name not in ("embed", *STOPS_THE_RUN):
                warnings.warn(f"meshmark: warning: method {g.method_label}: check {c.name!r} failed on {mesh.name}: "
                              f"{c.detail}; the sweep runs and the leaderboard flags it", ConformanceWarning, stacklevel=2)
        if log is not None:
            embed = next((c for c in checks if c.name == "embed" and c.status == FAIL), None)
            verdict = ("embedding failed, left to the sweep: " + embed.detail if embed is not None else
                       ", ".join(f"{c.name} {c.status}" for c in checks))
            log(f"check {g.method_label} on {mesh.name}: {verdict}")
