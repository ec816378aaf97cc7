"""``command``: a watermarking method that is an external program, in any language.

The method runs a tool by command templates, one process per embedding or extraction, without a
shell (each template is split with ``shlex``, then its placeholders are replaced token by token,
so a path with spaces stays one argument), in a fresh temporary folder removed afterwards::

    methods:
      - name: command
        label: my-tool
        params:
          embed: "my-tool embed {input} {output} --key {key} --bits {payload}"
          extract: "my-tool extract {tested} --key {key} --bits-out {result}"
          blind: true      # false: {original} is also given to extract
          n_bits: 64       # payload length; 0 = zero-bit (the tool reports rho)
          format: ply      # mesh files exchanged, written at full precision

Placeholders (any other ``{...}`` is left as it is, so awk or sed programs keep their braces):
``{input}`` the mesh to watermark, ``{output}`` where embed writes the watermarked mesh,
``{tested}`` the mesh to read, ``{original}`` the original (non-blind extraction), ``{key}`` the
stego-key (decimal), ``{payload}`` the bits as a 0/1 string, ``{n_bits}``, ``{record}`` a file
the tool may write at embedding and finds again at extraction (its bytes are kept in the
harness's record), ``{result}`` where extract writes its answer, ``{workdir}`` the temporary
folder (the tool's working directory). A relative program path (``tools/my-tool``) is relative
to the folder meshmark runs in; a bare name is looked up on ``PATH``.

Extract's answer is a JSON object, written to ``{result}`` (or printed on stdout when the template
has no ``{result}``): ``{"bits": "0110..."}`` for a multi-bit tool, or ``{"rho": r}`` (optionally
with ``"n_watermarked": m`` for a p-value) for a zero-bit one. The harness scores it itself, the
same way as for a built-in method (:func:`watermark.base.score_bits`, :func:`~watermark.base.score_rho`).

A tool that cannot be started, exits non-zero, times out, writes no mesh or an unreadable one,
changes the vertex count when it says it keeps the connectivity, or answers with bad JSON raises
:class:`ToolError` with the tool's last stderr line: in a sweep that is one ``status=error`` cell
(or one failed embedding), never a failed run.

Running a tool runs code: a config executes a command only when it names the ``command`` method
with its templates (``docs/plugins.md``).
"""
from __future__ import annotations

import base64
import json
import math
import os
import re
import shlex
import subprocess
import tempfile
from pathlib import Path
from typing import Sequence

import numpy as np

from .base import Method, check_payload, payload_from_key, register_method, score_bits, score_rho
from .errors import MeshError, MeshmarkError, ParameterError
from .mesh import Mesh, load_mesh_as_given, save_mesh
from .params import Param

PLACEHOLDERS = ("input", "output", "tested", "original", "key", "payload", "n_bits", "record", "result", "workdir")
_PLACEHOLDER = re.compile(r"\{(" + "|".join(PLACEHOLDERS) + r")\}")
FORMATS = ("ply", "obj", "off", "stl")


class ToolError(MeshmarkError):
    """The external tool failed (the message ends with its last line on stderr)."""


def fill_template(template: str, values: dict[str, str]) -> list[str]:
    """``template`` split as a shell would (``shlex``), each token's placeholders replaced."""
    try:
        tokens = shlex.split(template)
    except ValueError as exc:
        raise ParameterError(f"command template {template!r}: {exc}") from None
    if not tokens:
        raise ParameterError("command template is empty")

    def sub(m: re.Match) -> str:
        name = m.group(1)
        if name not in values:
            raise ParameterError(f"command template {template!r}: {{{name}}} is not available at this step")
        return values[name]

    return [_PLACEHOLDER.sub(sub, t) for t in tokens]


def _last_line(text: str) -> str:
    lines = [ln.strip() for ln in (text or "").splitlines() if ln.strip()]
    return lines[-1][:300] if lines else "(nothing on stderr)"


def run_tool(step: str, template: str, values: dict[str, str], workdir: Path, timeout_s: float) -> str:
    """Run one filled template in ``workdir``; return its stdout or raise :class:`ToolError`."""
    argv = fill_template(template, values)
    if os.sep in argv[0] and not os.path.isabs(argv[0]):  # the tool runs in workdir: keep a relative
        argv[0] = os.path.abspath(argv[0])  # program path relative to where meshmark runs
    try:
        proc = subprocess.run(argv, cwd=workdir, stdin=subprocess.DEVNULL, capture_output=True, text=True,
                              timeout=timeout_s, shell=False)
    except FileNotFoundError:
        raise ToolError(f"command {step}: program {argv[0]!r} not found") from None
    except PermissionError:
        raise ToolError(f"command {step}: program {argv[0]!r} is not executable") from None
    except subprocess.TimeoutExpired as exc:
        stderr = exc.stderr.decode(errors="replace") if isinstance(exc.stderr, bytes) else exc.stderr
        raise ToolError(f"command {step}: {argv[0]} timed out after {timeout_s:g} s: {_last_line(stderr)}") from None
    if proc.returncode != 0:
        raise ToolError(f"command {step}: {argv[0]} exited with status {proc.returncode}: {_last_line(proc.stderr)}")
    return proc.stdout


def parse_answer(text: str, where: str) -> dict:
    """The tool's JSON object (the whole text, or else its last non-empty line)."""
    candidates = [text] + [ln for ln in reversed(text.splitlines()) if ln.strip()][:1]
    for candidate in candidates:
        try:
            answer = json.loads(candidate)
        except (json.JSONDecodeError, TypeError):
            continue
        if isinstance(answer, dict):
            return answer
    shown = text.strip().replace("\n", " ")[:120] or "(empty)"
    raise ToolError(f"{where}: the answer is not a JSON object: {shown!r}")


def parse_bits(value, n_bits: int, where: str) -> np.ndarray:
    """A 0/1 string (or list) of exactly ``n_bits`` bits."""
    if isinstance(value, str):
        text = value.strip()
        if not re.fullmatch(r"[01]*", text):
            raise ToolError(f"{where}: 'bits' must be a string of 0 and 1, got {text[:40]!r}")
        bits = np.frombuffer(text.encode(), dtype=np.uint8) - ord("0")
    elif isinstance(value, list) and all(v in (0, 1) and not isinstance(v, float) for v in value):
        bits = np.asarray(value, dtype=np.uint8)
    else:
        raise ToolError(f"{where}: 'bits' must be a 0/1 string, got {type(value).__name__}")
    if len(bits) != n_bits:
        raise ToolError(f"{where}: {len(bits)} bits, expected {n_bits}")
    return bits.astype(np.int8)


def parse_rho(value, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or abs(value) > 1:
        raise ToolError(f"{where}: 'rho' must be a number in [-1, 1], got {value!r}")
    return float(value)


@register_method
class CommandMethod(Method):
    """An external tool behind the method interface (module docstring)."""

    name = "command"
    summary = "an external program run by command templates (any language; docs/plugins.md)"
    blind = False  # per setting: the 'blind' parameter
    params = (
        Param("embed", "str", "", "embed command template: writes {output} from {input}"),
        Param("extract", "str", "", "extract command template: reads {tested}, answers JSON in {result} or on stdout"),
        Param("blind", "bool", True, "false: extract is also given {original}"),
        Param("n_bits", "int", 64, "payload length; 0 = zero-bit (the tool answers rho)", "bits", low=0, high=65536),
        Param("format", "str", "ply", "mesh files exchanged with the tool (full precision)", choices=FORMATS),
        Param("timeout_s", "float", 600.0, "seconds one tool call may take", "s", low=0, low_open=True, high=86400),
        Param("keeps_connectivity", "bool", True, "the watermarked mesh has the input's vertices and faces count"),
        Param("threshold", "float", 0.5, "detected when rho > threshold", low=-1, high=1),
    )

    def is_blind(self, params: dict) -> bool:
        """The setting's ``blind`` parameter (the tool decides)."""
        return bool(params.get("blind", True))

    def validate(self, given: dict) -> dict:
        p = super().validate(given)
        for step in ("embed", "extract"):
            if not p[step].strip():
                raise ParameterError(f"method command: parameter {step!r} (the {step} command template) is required")
            fill_template(p[step], {k: "x" for k in PLACEHOLDERS})  # shlex errors now, not in a worker
        return p

    def embed(self, mesh: Mesh, key: int, payload: Sequence[int] | None = None, **params):
        p = self.validate(params)
        bits = None
        if p["n_bits"]:
            bits = payload_from_key(key, p["n_bits"]) if payload is None else check_payload(payload, p["n_bits"])
        elif payload is not None:
            raise ParameterError("method command: n_bits = 0 (zero-bit) takes no payload")
        fmt = p["format"]
        with tempfile.TemporaryDirectory(prefix="meshmark-command-") as tmp:
            work = Path(tmp)
            src, out, rec = work / f"input.{fmt}", work / f"output.{fmt}", work / "tool-record"
            save_mesh(mesh, src)
            values = self._values(work, key, bits, p, input=src, output=out, record=rec)
            run_tool("embed", p["embed"], values, work, p["timeout_s"])
            if not out.is_file():
                raise ToolError(f"command embed: the tool wrote no mesh at {{output}} ({out.name})")
            try:
                watermarked = load_mesh_as_given(out)  # the tool's mesh, not a repaired one
            except MeshError as exc:
                raise ToolError(f"command embed: the tool's mesh is unreadable: {str(exc).split(': ', 1)[-1]}") from None
            tool_record = _encode(rec.read_bytes()) if rec.is_file() else None
        if p["keeps_connectivity"] and (watermarked.n_vertices, watermarked.n_faces) != (mesh.n_vertices, mesh.n_faces):
            raise ToolError(f"command embed: the tool returned {watermarked.n_vertices} vertices and "
                            f"{watermarked.n_faces} faces for {mesh.n_vertices} and {mesh.n_faces} "
                            f"(keeps_connectivity: true)")
        if p["keeps_connectivity"]:
            watermarked = Mesh(watermarked.vertices, mesh.faces, mesh.name)
        record = {"method": self.name, "key": int(key), "payload": None if bits is None else bits.tolist(),
                  "params": p, "tool_record": tool_record, "original": {"sha256": mesh.sha256}}
        return watermarked, record

    def extract(self, tested: Mesh, record: dict, original: Mesh | None = None):
        p = self.validate(record["params"])
        if not p["blind"] and original is None:
            raise ParameterError("method command: blind: false, so extraction needs the original mesh")
        key = int(record["key"])
        bits = None if record.get("payload") is None else check_payload(record["payload"], p["n_bits"])
        fmt = p["format"]
        with tempfile.TemporaryDirectory(prefix="meshmark-command-") as tmp:
            work = Path(tmp)
            tested_path, result, rec = work / f"tested.{fmt}", work / "result.json", work / "tool-record"
            save_mesh(tested, tested_path)
            extra = {}
            if not p["blind"]:
                extra["original"] = work / f"original.{fmt}"
                save_mesh(original, extra["original"])
            if record.get("tool_record") is not None:
                rec.write_bytes(_decode(record["tool_record"]))
            values = self._values(work, key, bits, p, tested=tested_path, result=result, record=rec, **extra)
            stdout = run_tool("extract", p["extract"], values, work, p["timeout_s"])
            if "{result}" in p["extract"]:
                if not result.is_file():
                    raise ToolError("command extract: the tool wrote no answer at {result}")
                text = result.read_text(errors="replace")
            else:
                text = stdout
        where = "command extract"
        answer = parse_answer(text, where)
        if p["n_bits"]:
            if "bits" not in answer:
                raise ToolError(f"{where}: the answer has no 'bits' (n_bits = {p['n_bits']})")
            return score_bits(bits, parse_bits(answer["bits"], p["n_bits"], where), p["threshold"])
        if "rho" not in answer:
            raise ToolError(f"{where}: the answer has no 'rho' (zero-bit tool)")
        m = answer.get("n_watermarked")
        if m is not None and (isinstance(m, bool) or not isinstance(m, int) or m < 0):
            raise ToolError(f"{where}: 'n_watermarked' must be a non-negative integer, got {m!r}")
        return score_rho(parse_rho(answer["rho"], where), p["threshold"], m)

    @staticmethod
    def _values(work: Path, key: int, bits, p: dict, **paths) -> dict[str, str]:
        values = {"key": str(int(key)), "n_bits": str(p["n_bits"]), "workdir": str(work),
                  "payload": "" if bits is None else "".join(map(str, bits.tolist()))}
        values.update({k: str(v) for k, v in paths.items()})
        return values


def _encode(data: bytes) -> dict:
    try:
        return {"text": data.decode("utf-8")}
    except UnicodeDecodeError:
        return {"base64": base64.b64encode(data).decode("ascii")}


def _decode(stored: dict) -> bytes:
    if "text" in stored:
        return stored["text"].encode("utf-8")
    return base64.b64decode(stored["base64"])
