"""The conformance checks, one function each: ``check_x(subject, ...) -> Check`` (pass / warn /
fail / skip with a one-line detail). ``bench.conformance`` runs them in order; the thresholds are
the module's constants and ``docs/submitting.md`` explains them.
"""
from __future__ import annotations

import json
import math
import os
import re
import time
from dataclasses import dataclass, field

import numpy as np

from attacks import apply_attack
from watermark.base import Method, check_record, json_default
from watermark.errors import MeshmarkError
from watermark.mesh import Mesh

from bench.metrics import measure
from bench.sweep.calibrate import strength_bounds

from .probes import BLOB_SUBDIVISIONS, blob, mesh_digest, peak_memory, record_text

PASS, WARN, FAIL, SKIP = "pass", "warn", "fail", "skip"

#: wrong keys extracted from the marked mesh; 2 or more detecting fails, 1 warns
N_WRONG_KEYS = 6
#: a multi-bit method whose mean wrong-key BER is below this reads the payload without its key
WRONG_KEY_BER_MIN = 0.25
#: noisy copies (noise_gaussian sigma, in bounding-box diagonals) of each clean model in the FPR check
NULL_SIGMAS = (2.5e-4, 5e-4, 1e-3, 2e-3)
#: share of clean meshes detected above which the FPR check fails (above 0 it warns)
FPR_FAIL = 0.05
#: the calibration check's strengths, as multiples of the setting's strength
STRENGTH_FACTORS = (0.5, 1.0, 2.0)
#: an embedding slower than this (s) or a peak above this (bytes) at a checked size warns
SLOW_S, LARGE_BYTES = 60.0, 2 * 1024 ** 3


@dataclass
class Check:
    name: str
    status: str
    detail: str

    def to_dict(self) -> dict:
        return {"name": self.name, "status": self.status, "detail": self.detail}


@dataclass
class Subject:
    """The method under check and what every check shares: its parameters, the check's key, the
    primary mesh with its marked copy (made under the network guard), and the models it embeds in."""

    method: Method
    params: dict
    key: int
    mesh: Mesh
    marked: Mesh | None = None
    record: dict | None = None
    t_embed_s: float = 0.0
    embedded: set = field(default_factory=set)  # names of the models the method embeds in
    selfcheck: str | None = None  # the read-back criterion asked for (a config's selfcheck:); None: declared

    def embed(self, mesh: Mesh, key: int | None = None, payload=None, **over):
        """The method's embedding with the subject's parameters (``over`` replacing some)."""
        return self.method.embed(mesh, self.key if key is None else key, payload, **dict(self.params, **over))

    def extract(self, tested: Mesh, record: dict, original: Mesh):
        return self.method.extract(tested, record, original)  # the original always, as the sweep passes it

    @property
    def criterion(self) -> str:
        """The read-back criterion: the one asked for, else the method's declared ``selfcheck``."""
        from watermark.selfcheck import criterion_of

        return criterion_of(self.method, self.selfcheck)[0]


def one_line(exc: BaseException, limit: int = 240) -> str:
    """``Type: first line of the message``, cut at ``limit`` characters."""
    text = str(exc).strip()
    line = f"{type(exc).__name__}: {text.splitlines()[0] if text else ''}"
    return line if len(line) <= limit else line[:limit - 3] + "..."


def _figures(result) -> str:
    ber = "" if result.ber is None else f", BER {result.ber:.3g}"
    return f"rho {result.rho:.4g}{ber}, {'detected' if result.detected else 'not detected'}"


def _intact(result) -> bool:
    return bool(result.detected) and (result.ber is None or result.ber == 0)


def _diff(a: Mesh, b: Mesh, original: Mesh) -> str:
    """'max |Δ| x against a mark of y' (same shapes), else the shapes."""
    if a.vertices.shape != b.vertices.shape:
        return f"{a.n_vertices} vs {b.n_vertices} vertices"
    delta = float(np.abs(a.vertices - b.vertices).max())
    mark = (f" against a mark of {float(np.abs(a.vertices - original.vertices).max()):.2g}"
            if a.vertices.shape == original.vertices.shape else "")
    return f"max |delta| {delta:.2g}{mark}" if delta else "same vertices, different faces"


# -- the cheap part (also run by `meshmark run` for plugin methods) ---------------------------------------
def check_determinism(s: Subject, second=None) -> Check:
    """Same key, same bytes: embedded again in this process, and (``second``: the answer of
    ``probes.second_process_answer``) in another process."""
    again, rec2 = s.embed(s.mesh)
    if mesh_digest(again) != mesh_digest(s.marked):
        return Check("determinism", FAIL, f"the same key gave another mesh in the same process "
                     f"({_diff(s.marked, again, s.mesh)}): draw every random number from the key "
                     f"(watermark.base.key_rng), seed the solvers' start vectors")
    notes = [] if record_text(rec2) == record_text(s.record) else ["the record differs between two embeddings"]
    where = "twice in this process"
    if second is not None:
        if "error" in second:
            notes.append(f"the second process could not embed ({second['error']})")
        elif second["mesh"] != mesh_digest(s.marked):
            return Check("determinism", FAIL, "the same key gave another mesh in a second process (same bytes "
                         "twice in this one): a hash seed, an unseeded generator or a solver start vector; "
                         "draw every random number from the key")
        else:
            where += " and in a second process"
            if second["record"] != record_text(s.record):
                notes.append("the second process's record differs")
    if notes:
        return Check("determinism", WARN, f"same mesh bytes {where}; " + "; ".join(notes))
    return Check("determinism", PASS, f"same mesh bytes and record {where}")


def check_key_dependence(s: Subject) -> Check:
    """Another key with the same payload marks another mesh, and wrong keys do not detect."""
    other = s.key + 1
    payload = s.record.get("payload")
    marked2, _ = s.embed(s.mesh, other, payload)
    same_mark = mesh_digest(marked2) == mesh_digest(s.marked)
    wrong = [int(k) for k in np.random.default_rng(np.random.SeedSequence([s.key, 35])).integers(0, 2**31, N_WRONG_KEYS)
             if int(k) != s.key]
    results = [s.extract(s.marked, dict(s.record, key=k), s.mesh) for k in wrong]
    hits = sum(bool(r.detected) for r in results)
    bers = [r.ber for r in results if r.ber is not None]
    mean_ber = float(np.mean(bers)) if bers else None
    figures = (f"{hits} of {len(wrong)} wrong keys detect (max rho {max(r.rho for r in results):.3g}"
               + (f", mean BER {mean_ber:.3g})" if mean_ber is not None else ")"))
    if same_mark:
        return Check("key dependence", FAIL, f"keys {s.key} and {other} mark the same mesh (same payload); {figures}: "
                     f"the mark must be drawn from the key")
    if hits >= 2 or (mean_ber is not None and mean_ber < WRONG_KEY_BER_MIN):
        return Check("key dependence", FAIL, f"{figures}: extraction reads the mark without its key "
                     f"(derive every keyed quantity from record['key'])")
    if hits == 1:
        return Check("key dependence", WARN, f"keys give different marks; {figures}")
    return Check("key dependence", PASS, f"keys give different marks; {figures}")


def _walk(value, path="record"):
    if isinstance(value, dict):
        for k, v in value.items():
            yield from _walk(v, f"{path}.{k}")
    elif isinstance(value, (list, tuple)):
        for i, v in enumerate(value):
            yield from _walk(v, f"{path}[{i}]")
    else:
        yield path, value


def _absolute(text: str) -> bool:
    return bool(os.path.isabs(text) or re.match(r"^[A-Za-z]:[\\/]", text) or text.startswith("~/"))


def check_record_contract(s: Subject) -> Check:
    """``watermark.base.check_record``; a JSON round trip extracts the same; no absolute path; the key
    nowhere but ``record['key']`` (the wrong-key runs replace only that)."""
    try:
        check_record(s.record, s.method.name)
    except MeshmarkError as exc:
        return Check("record contract", FAIL, str(exc))
    for path, value in _walk({k: v for k, v in s.record.items() if k != "key"}):
        if isinstance(value, str) and _absolute(value):
            return Check("record contract", FAIL, f"{path} holds an absolute path {value!r}: a record travels "
                         f"between machines; store a name or a hash")
        if (isinstance(value, (int, np.integer)) and not isinstance(value, bool) and int(value) == s.key) or \
                (isinstance(value, str) and str(s.key) in value):
            return Check("record contract", FAIL, f"{path} holds the key {s.key}: the wrong-key runs replace only "
                         f"record['key']; derive keyed values from it at extraction")
    back = json.loads(json.dumps(s.record, default=json_default))
    a, b = s.extract(s.marked, s.record, s.mesh), s.extract(s.marked, back, s.mesh)
    if (a.rho, a.ber, a.detected) != (b.rho, b.ber, b.detected):
        return Check("record contract", FAIL, f"extraction with the record read back from JSON differs ({_figures(b)} "
                     f"against {_figures(a)}): keep the record to JSON types")
    size = len(record_text(s.record))
    return Check("record contract", PASS, f"required keys, JSON round trip extracts the same, no absolute path, "
                 f"key only in record['key'] ({size} bytes)")


# -- the rest ---------------------------------------------------------------------------------------------
def check_readback(s: Subject) -> Check:
    """The self-check of the sweep (``watermark.selfcheck.check_embedding``, the PLY storage) under the
    method's declared criterion."""
    from watermark.selfcheck import check_embedding, storage_for

    if s.criterion == "off":
        return Check("read-back", SKIP, "selfcheck 'off': the sweep does not check the read-back")
    storage = storage_for(".ply")
    try:
        check_embedding(s.method, s.mesh, s.marked, s.record, storage, s.criterion)
    except MeshmarkError as exc:
        return Check("read-back", FAIL, str(exc))
    res = s.extract(s.marked, s.record, s.mesh)
    return Check("read-back", PASS, f"criterion {s.criterion!r} met from the mesh as the sweep stores it "
                 f"({storage}): {_figures(res)}")


#: (attack, level) a blind method must survive, and whether failing it is a contract failure
INVARIANCES = (("reorder", {}, True), ("similarity", {}, True), ("float32", {}, False))


def _as_good(res, base) -> bool:
    """``res`` reads the mark as well as the unattacked ``base`` (detected alike, BER and rho no worse
    than rounding)."""
    return (bool(res.detected) == bool(base.detected) and res.rho >= base.rho - 1e-9
            and (res.ber is None or base.ber is None or res.ber <= base.ber))


def check_invariance(s: Subject) -> Check:
    """Reorder, a random similarity, float32 round trip: the mark reads as well as from the unattacked
    mesh (detected, BER 0 when the embedding reads back). A blind method claims the first two (fail);
    float32 is a storage choice (warn); a non-blind method claims none (warn)."""
    blind = bool(s.params.get("blind", s.method.blind))
    base = s.extract(s.marked, s.record, s.mesh)
    broken, status = [], PASS
    for name, level, claimed in INVARIANCES:
        res = s.extract(apply_attack(name, s.marked, 1, **level), s.record, s.mesh)
        if not _as_good(res, base):
            broken.append(f"{name}: {_figures(res)}")
            status = FAIL if (blind and claimed) else (WARN if status != FAIL else status)
    kind = "blind" if blind else "non-blind"
    if broken:
        return Check("invariance", status, f"{kind}; reads worse than unattacked ({_figures(base)}) after "
                     + "; ".join(broken))
    return Check("invariance", PASS, f"{kind}; reorder, similarity and float32 round trip read as unattacked "
                 f"({_figures(base)})")


def check_false_positives(s: Subject, models: list[Mesh]) -> Check:
    """Each model unwatermarked, clean and with noise (``NULL_SIGMAS``), extracted with the record of
    its own embedding (the sweep's ``h0_unwatermarked``): the share detected."""
    hits = total = 0
    rhos, skipped = [], []
    for mesh in models:
        if mesh is s.mesh:
            record = s.record
        else:
            try:
                _, record = s.embed(mesh)
                s.embedded.add(mesh.name)
            except Exception as exc:  # noqa: BLE001
                skipped.append(f"{mesh.name}: {one_line(exc)}")
                continue
        for j, sigma in enumerate((None, *NULL_SIGMAS)):
            tested = mesh if sigma is None else apply_attack("noise_gaussian", mesh, j, sigma=sigma)
            res = s.extract(tested, record, mesh)
            hits, total = hits + bool(res.detected), total + 1
            rhos.append(res.rho)
    if not total:
        return Check("false positives", WARN, "no model to test: " + "; ".join(skipped))
    share = hits / total
    threshold = s.method.validate(s.params).get("threshold")
    detail = (f"{hits} of {total} unwatermarked meshes detected ({share:.0%}; max rho {max(rhos):.3g}"
              + (f", threshold {threshold}" if threshold is not None else "") + ")"
              + (f"; not embedded: {'; '.join(skipped)}" if skipped else ""))
    status = FAIL if share > FPR_FAIL else WARN if hits or skipped else PASS
    return Check("false positives", status, detail)


def check_calibration(s: Subject, param: str = "alpha") -> Check:
    """Embedding d_MRMS at three strengths (``STRENGTH_FACTORS`` of the setting's, inside the declared
    range) must increase: ``bench.sweep.calibrate`` assumes it."""
    spec = {p.name: p for p in s.method.params}.get(param)
    if spec is None or spec.kind != "float":
        floats = [p.name for p in s.method.params if p.kind == "float"]
        return Check("calibration", SKIP, f"no float parameter {param!r} to calibrate (a config names it with "
                     f"calibrate.param; float parameters: {', '.join(floats) or 'none'})")
    lo, hi = strength_bounds(spec)
    base = float(s.params.get(param, spec.default) or math.sqrt(lo * hi))
    factors = STRENGTH_FACTORS if base * max(STRENGTH_FACTORS) <= hi else tuple(f / 4 for f in STRENGTH_FACTORS)
    strengths = [min(max(base * f, lo), hi) for f in factors]
    d = []
    for x in strengths:
        try:
            marked = s.marked if x == base and s.marked is not None else s.embed(s.mesh, **{param: x})[0]
        except Exception as exc:  # noqa: BLE001
            return Check("calibration", WARN, f"{param} = {x:.4g} does not embed ({one_line(exc)})")
        d.append(measure(["mrms"], s.mesh, marked)["mrms"])
    pairs = ", ".join(f"{x:.4g}: {v:.3g}" for x, v in zip(strengths, d))
    if all(b > a for a, b in zip(d, d[1:])):
        return Check("calibration", PASS, f"d_MRMS grows with {param} ({pairs})")
    return Check("calibration", FAIL, f"d_MRMS does not grow with {param} ({pairs}): calibration "
                 f"(calibrate: in a config) searches a strength whose distortion grows with it; make "
                 f"{param} grow the distortion, or calibrate another parameter (calibrate.param)")


def check_smallest_mesh(s: Subject) -> Check:
    """The smallest test blob (``probes.blob``) the method embeds in and reads back from."""
    from watermark.selfcheck import check_embedding

    below = None
    for sub in BLOB_SUBDIVISIONS:
        mesh = blob(sub)
        try:
            marked, record = s.embed(mesh)
            if s.criterion != "off":
                check_embedding(s.method, mesh, marked, record, criterion=s.criterion)
        except Exception as exc:  # noqa: BLE001
            below = f"{mesh.n_vertices} vertices: {one_line(exc)}"
            continue
        tail = f"; {below}" if below else " (the smallest tried)"
        return Check("smallest mesh", PASS, f"embeds in {mesh.n_vertices} vertices{tail}")
    return Check("smallest mesh", WARN, f"embeds in none of the test blobs up to {below}")


def _size(n: int) -> str:
    return f"{n / 2**20:.1f} MiB" if n >= 2**20 else f"{n / 2**10:.0f} KiB"


def _fresh(mesh: Mesh) -> Mesh:
    """A copy of ``mesh`` without what a method cached on it (an eigenbasis, a frame)."""
    return Mesh(mesh.vertices.copy(), mesh.faces.copy(), mesh.name)


def check_cost(s: Subject, meshes: list[Mesh]) -> Check:
    """Time and peak memory (tracemalloc) of embed + extract at the smallest and the largest of
    ``meshes`` the method embeds in (the false-positive check embedded each), each on a fresh copy
    (a method may cache per mesh) and after a first call (imports, compilation): time untraced,
    memory from another embedding, traced."""
    embedded = sorted((m for m in meshes if m.name in s.embedded or m is s.mesh), key=lambda m: m.n_vertices)
    parts, status = [], PASS
    for mesh in dict.fromkeys((embedded[0], embedded[-1])):
        fresh = _fresh(mesh)
        t0 = time.perf_counter()
        marked, record = s.embed(fresh)
        t_e = time.perf_counter() - t0
        t0 = time.perf_counter()
        s.extract(marked, record, fresh)
        t_x = time.perf_counter() - t0
        _, peak = peak_memory(lambda: s.embed(_fresh(mesh)))
        if t_e > SLOW_S or peak > LARGE_BYTES:
            status = WARN
        parts.append(f"{mesh.name} ({mesh.n_vertices} v): embed {t_e:.2f} s, extract {t_x:.2f} s, "
                     f"peak {_size(peak)}")
    return Check("time and memory", status, "; ".join(parts))
