"""What the conformance checks measure a method with: the bytes of a marked mesh, a second Python
process that embeds the same, a guard that refuses network connections, the test blobs of the
smallest-mesh search, and peak memory.

The second process (:func:`start_second_process`) is ``python -c`` running :func:`child_main`: it
imports ``watermark`` first (numpy's AVX-512 loops off, as in every meshmark process), imports the
same plugins (a file plugin's text travels with it, as it does to a sweep's workers:
``watermark.plugins.ensure_plugins``), loads the mesh from an ``.npz`` of its exact arrays,
embeds and prints the digest. It inherits the environment but draws its own hash seed
(``PYTHONHASHSEED=random``), so a method whose result depends on ``hash`` of a string or the
iteration order of a ``set`` of strings shows up as well.
"""
from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import json
import os
import socket
import subprocess
import sys
import tracemalloc
from pathlib import Path

import numpy as np

from watermark.base import json_default
from watermark.mesh import Mesh


def mesh_digest(mesh: Mesh) -> str:
    """SHA-256 of the vertex and face arrays' bytes (float64 and int64, C order)."""
    h = hashlib.sha256(np.ascontiguousarray(mesh.vertices, dtype=np.float64).tobytes())
    h.update(np.ascontiguousarray(mesh.faces, dtype=np.int64).tobytes())
    return h.hexdigest()


def record_text(record: dict) -> str:
    """The record as the harness stores it (JSON, keys sorted)."""
    return json.dumps(record, default=json_default, sort_keys=True)


# -- the second process ---------------------------------------------------------------------------------
def start_second_process(folder: Path, mesh: Mesh, method: str, key: int, params: dict,
                         plugins: tuple) -> subprocess.Popen:
    """Start ``python -c`` embedding ``mesh`` with ``method`` and ``key`` (:func:`child_main`);
    read its answer with :func:`second_process_answer`. ``plugins``: ``PluginSource`` values."""
    np.savez(folder / "mesh.npz", vertices=mesh.vertices, faces=mesh.faces)
    job = {"mesh": str(folder / "mesh.npz"), "name": mesh.name, "method": method, "key": int(key),
           "params": params, "plugins": [dataclasses.asdict(p) for p in plugins]}
    (folder / "job.json").write_text(json.dumps(job, default=json_default))
    code = "import watermark; from bench.conformance.probes import child_main; child_main()"
    env = dict(os.environ, PYTHONHASHSEED="random")  # its own hash seed, whatever this process was given
    return subprocess.Popen([sys.executable, "-c", code, str(folder / "job.json")], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, cwd=os.getcwd(), env=env)


def second_process_answer(proc: subprocess.Popen, timeout: float = 600) -> dict:
    """The second process's answer: ``{"mesh": digest, "record": text}`` or ``{"error": line}``."""
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.communicate()
        return {"error": f"no answer within {timeout:g} s"}
    lines = [l for l in out.splitlines() if l.startswith("{")]
    if proc.returncode != 0 or not lines:
        tail = [l for l in err.strip().splitlines() if l.strip()]
        return {"error": f"exit {proc.returncode}: {tail[-1] if tail else 'no output'}"}
    return json.loads(lines[-1])


def child_main() -> None:
    """The second process (module docstring): argv[1] is the job file."""
    from watermark.base import get_method
    from watermark.plugins import PluginSource, ensure_plugins

    job = json.loads(Path(sys.argv[1]).read_text())
    try:
        ensure_plugins(tuple(PluginSource(**p) for p in job["plugins"]), where="--plugin")
        arrays = np.load(job["mesh"])
        mesh = Mesh(arrays["vertices"], arrays["faces"], job["name"])
        wm, record = get_method(job["method"]).embed(mesh, job["key"], None, **job["params"])
        print(json.dumps({"mesh": mesh_digest(wm), "record": record_text(record)}))
    except Exception as exc:  # noqa: BLE001 - reported by the parent as the check's detail
        print(json.dumps({"error": f"{type(exc).__name__}: {str(exc).strip().splitlines()[0] if str(exc).strip() else ''}"}))


# -- no network ------------------------------------------------------------------------------------------
@contextlib.contextmanager
def no_network(attempts: list):
    """Refuse every internet connection and name lookup inside the block (``OSError``), appending
    what was tried to ``attempts``. Local (``AF_UNIX``) sockets are left alone."""
    connect, connect_ex, getaddrinfo = socket.socket.connect, socket.socket.connect_ex, socket.getaddrinfo

    def refuse(what):
        attempts.append(what)
        return OSError(f"meshmark check: network access refused ({what})")

    def guarded(self, address, *a, **k):
        if self.family in (socket.AF_INET, socket.AF_INET6):
            raise refuse(f"connect {address!r}")
        return connect(self, address, *a, **k)

    def guarded_ex(self, address, *a, **k):
        if self.family in (socket.AF_INET, socket.AF_INET6):
            raise refuse(f"connect {address!r}")
        return connect_ex(self, address, *a, **k)

    def lookup(host, *a, **k):
        raise refuse(f"look up {host!r}")

    socket.socket.connect, socket.socket.connect_ex, socket.getaddrinfo = guarded, guarded_ex, lookup
    try:
        yield attempts
    finally:
        socket.socket.connect, socket.socket.connect_ex, socket.getaddrinfo = connect, connect_ex, getaddrinfo


# -- memory ---------------------------------------------------------------------------------------------
def peak_memory(fn) -> tuple[object, int]:
    """``(fn(), peak bytes)``: the peak of Python and NumPy allocations during ``fn`` (tracemalloc;
    memory a compiled library allocates itself, as ARPACK's workspace, is not seen)."""
    was = tracemalloc.is_tracing()
    if not was:
        tracemalloc.start()
    tracemalloc.reset_peak()
    base = tracemalloc.get_traced_memory()[0]
    try:
        out = fn()
        return out, max(0, tracemalloc.get_traced_memory()[1] - base)
    finally:
        if not was:
            tracemalloc.stop()


# -- test meshes ----------------------------------------------------------------------------------------
#: icosphere subdivisions of the smallest-mesh search: 42, 162, 642, 2562, 10242 vertices
BLOB_SUBDIVISIONS = (1, 2, 3, 4, 5)


def blob(subdivisions: int) -> Mesh:
    """A closed, smooth, asymmetric test mesh: an icosphere (``subdivisions``) with smooth radial
    bumps, scaled 1 : 0.8 : 0.6 (no symmetry a frame-based method would trip over)."""
    import trimesh

    s = trimesh.creation.icosphere(subdivisions=subdivisions)
    v = np.asarray(s.vertices, dtype=np.float64)
    x, y, z = v.T
    r = 1.0 + 0.18 * np.sin(3 * x + 1.0) * np.cos(2 * y + 0.5) + 0.08 * np.sin(5 * z + 2.0)
    return Mesh(v * r[:, None] * np.array([1.0, 0.8, 0.6]), np.asarray(s.faces), f"blob{subdivisions}")
