"""Issue 8, faults: a failing cell is an error row and the sweep goes on (exit status 1); a worker
process that dies gives error rows, not a hang; a write that fails (disk full, read-only) leaves
the file already there intact and no temporary file behind.

Test-only attacks are registered by a fixture (and removed afterwards, so that the registry other
tests see is the built-in one). Worker processes are forked (Linux), so they inherit them.
"""
from __future__ import annotations

import csv
import errno
import io
import multiprocessing
import os
import signal
from pathlib import Path

import numpy as np
import pytest

from attacks.registry import ATTACKS, attack
from bench.sweep import results as results_mod
from bench.cli import main
from bench.sweep.config import load_config
from bench.sweep.runner import make_plan
from bench.sweep.driver import execute
from gate import take_ticket, wait_for
from watermark import mesh as mesh_mod
from watermark.errors import MeshmarkError
from watermark.mesh import Mesh, load_mesh, save_mesh
from watermark.params import Param

DATA = Path(__file__).resolve().parent / "data"
SMALL = DATA / "bad" / "awkward_boundary.obj"  # 113 vertices
PARENT_PID = os.getpid()

needs_fork = pytest.mark.skipif(multiprocessing.get_start_method() != "fork",
                                reason="the test-only attacks reach the workers by fork")


def _fault(mesh: Mesh, rng, kind: str) -> Mesh:
    """Fail the way ``kind`` says: an exception of some type, a NaN mesh, not a mesh at all."""
    if kind == "runtime":
        raise RuntimeError("boom")
    if kind == "zero":
        return mesh.with_vertices(mesh.vertices / 0 * 0)  # NaN from 0/0, with a numpy warning
    if kind == "division":
        raise ZeroDivisionError("division by zero")
    if kind == "memory":
        raise MemoryError("cannot allocate")
    if kind == "meshmark":
        raise MeshmarkError("a clean refusal")
    if kind == "not_a_mesh":
        return None
    if kind == "index":
        return Mesh(mesh.vertices, mesh.faces + mesh.n_vertices, mesh.name)
    return mesh


def _die(mesh: Mesh, rng, how: str, below: int, hold: str) -> Mesh:
    """In a worker process, end it abruptly when the mesh has fewer than ``below`` vertices.

    With ``hold`` (a folder), the two meet at a known point instead of racing (issue 34): the first
    cell on a larger mesh writes ``hold/held`` and waits there until its worker is terminated (the
    pool stops every worker when one dies), a later one passes; the small mesh's cell dies only once
    ``held`` exists, so the other group is surely running when its worker dies."""
    folder = Path(hold) if hold else None
    if mesh.n_vertices >= below:
        if folder is not None and take_ticket(folder) == 0:
            (folder / "held").touch()
            wait_for(lambda: False, "the worker holding the larger mesh was not terminated", timeout=100)
        return mesh
    if os.getpid() == PARENT_PID:
        raise RuntimeError("test_die runs in the test process; not killing it")
    if folder is not None:
        wait_for((folder / "held").exists, "the larger mesh's cell never reached the gate", timeout=100)
    if how == "exit":
        os._exit(17)
    os.kill(os.getpid(), signal.SIGKILL)
    return mesh


@pytest.fixture(scope="module", autouse=True)
def fault_attacks():
    added = []
    for name, func, params in (
        ("test_fault", _fault, (Param("kind", "str", "runtime", "how to fail"),)),
        ("test_die", _die, (Param("how", "str", "exit", "os._exit or SIGKILL", choices=("exit", "kill")),
                            Param("below", "int", 1000, "die on meshes with fewer vertices"),
                            Param("hold", "str", "", "a folder where the two groups meet (empty: none)"))),
    ):
        if name not in ATTACKS:
            attack(name, params=params, family="fault")(func)
            added.append(name)
    yield
    for name in added:
        ATTACKS.pop(name, None)


def _config(tmp_path: Path, attacks: str, models: str = f"['{SMALL}']", extra: str = "") -> Path:
    p = tmp_path / "faults.yaml"
    p.write_text(
        "name: faults\n"
        f"models: {models}\n"
        "methods: [{name: cho2007_mean, params: {n_bits: 8}}]\n"
        f"attacks: {attacks}\n"
        "metrics: [mrms]\nattack_metrics: []\nplots: false\n" + extra
    )
    return p


def _plan(cfg_path: Path):
    cfg, _ = load_config(cfg_path)
    return cfg, make_plan(cfg, cfg_path)


def _read_csv(path: Path) -> list[dict]:
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


FAULTS = "[{name: none}, {name: test_fault, levels: {kind: [runtime, zero, division, memory, meshmark, " \
         "not_a_mesh, index, fine]}}, {name: noise_uniform}]"
EXPECTED_ERRORS = {
    "runtime": "attack: RuntimeError: boom",
    "zero": "attack: MeshError: awkward_boundary: 113 vertices have NaN or infinite coordinates",
    "division": "attack: ZeroDivisionError: division by zero",
    "memory": "attack: MemoryError: cannot allocate",
    "meshmark": "attack: MeshmarkError: a clean refusal",
    "not_a_mesh": "attack: TypeError: attack test_fault returned NoneType, not Mesh",
    "index": "attack: MeshError: ",
}


def _check_fault_rows(rows: list[dict]):
    assert len(rows) == 10
    by_kind = {}
    for r in rows:
        level = r["level"] if isinstance(r["level"], str) else ""
        kind = level.split('"kind":"')[1].split('"')[0] if "kind" in level else r["attack"]
        by_kind[kind] = r
    for kind, err in EXPECTED_ERRORS.items():
        assert by_kind[kind]["status"] == "error", kind
        assert by_kind[kind]["error"].startswith(err), (kind, by_kind[kind]["error"])
        assert "\n" not in by_kind[kind]["error"]
    for kind in ("none", "fine", "noise_uniform"):  # the sweep went on around the failures
        assert by_kind[kind]["status"] == "ok", (kind, by_kind[kind].get("error"))
        assert float(by_kind[kind]["rho"]) == float(by_kind[kind]["rho"])  # a number, not NaN


def test_failing_cells_become_error_rows(tmp_path):
    cfg, plan = _plan(_config(tmp_path, FAULTS))
    with np.errstate(all="ignore"):
        rows = execute(plan, cfg, jobs=1, progress=False)
    _check_fault_rows(rows)


def test_run_with_failing_cells_exits_1_and_keeps_every_row(tmp_path, capsys):
    out = tmp_path / "out"
    with np.errstate(all="ignore"):
        rc = main(["run", str(_config(tmp_path, FAULTS)), "--out", str(out), "--quiet"])
    err = capsys.readouterr().err
    assert rc == 1, err
    assert "7 cell(s) failed; first: test_fault" in err
    rows = _read_csv(out / "results.csv")
    _check_fault_rows(rows)
    assert (out / "manifest.json").is_file()


@needs_fork
def test_failing_cells_in_workers_give_the_same_rows(tmp_path):
    cfg, plan = _plan(_config(tmp_path, FAULTS, models=f"['{SMALL}', '{DATA / 'bad' / 'awkward_planar.obj'}']"))
    with np.errstate(all="ignore"):
        serial = execute(plan, cfg, jobs=1, progress=False)
        parallel = execute(plan, cfg, jobs=2, progress=False)
    timing = set(results_mod.TIMING_COLUMNS)
    strip = [{k: v for k, v in r.items() if k not in timing} for r in serial]
    assert strip == [{k: v for k, v in r.items() if k not in timing} for r in parallel]
    _check_fault_rows(serial[:10])


class _Timeout(Exception):
    pass


def _execute_with_deadline(plan, cfg, jobs: int, seconds: int = 120):
    """execute() or _Timeout: a hang fails the test instead of blocking the suite."""
    def on_alarm(signum, frame):
        raise _Timeout(f"execute did not return within {seconds} s")

    old = signal.signal(signal.SIGALRM, on_alarm)
    signal.alarm(seconds)
    try:
        return execute(plan, cfg, jobs=jobs, progress=False)
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)


DIE = "[{name: test_die, levels: {how: %s}}, {name: none}, {name: noise_uniform}]"
TWO_MODELS = f"['{SMALL}', pymeshlab:cow]"  # the small model's group dies, the cow's would not


@needs_fork
@pytest.mark.parametrize("how", ["exit", "kill"])
@pytest.mark.slow
def test_dead_worker_gives_error_rows_not_a_hang(how, tmp_path):
    cfg, plan = _plan(_config(tmp_path, DIE % how, models=TWO_MODELS))
    rows = _execute_with_deadline(plan, cfg, jobs=2)
    assert len(rows) == 6  # every cell has its row
    small = [r for r in rows if r["model"] == str(SMALL)]
    assert len(small) == 3
    for r in small:
        assert r["status"] == "error"
        assert r["error"].startswith("worker: BrokenProcessPool: "), r["error"]
    assert [r["attack"] for r in rows] == ["test_die", "none", "noise_uniform"] * 2  # plan order


@needs_fork
@pytest.mark.filterwarnings("ignore:'str' is not supported as a fill value")  # the rows lack method_params
def test_run_with_a_dead_worker_exits_1(tmp_path, capsys):
    out = tmp_path / "out"
    cfg = _config(tmp_path, DIE % "kill", models=TWO_MODELS)

    def on_alarm(signum, frame):
        raise _Timeout("meshmark run hung after a worker died")

    old = signal.signal(signal.SIGALRM, on_alarm)
    signal.alarm(120)
    try:
        rc = main(["run", str(cfg), "--out", str(out), "--jobs", "2", "--quiet"])
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)
    err = capsys.readouterr().err
    assert rc == 1, err
    assert "BrokenProcessPool" in err
    rows = _read_csv(out / "results.csv")
    assert len(rows) == 6 and {r["status"] for r in rows if r["model"] == str(SMALL)} == {"error"}


FIX_BROKEN_POOL = (
    "bench/sweep/runner.py execute: on BrokenProcessPool every unfinished future fails, so groups that "
    "shared the pool with the dead worker get error rows too; collect the groups whose future raised "
    "BrokenProcessPool and re-run each alone in a fresh ProcessPoolExecutor(max_workers=1): a group that "
    "kills its worker again gets the 'worker:' error rows, the others their real rows"
)


@needs_fork
@pytest.mark.slow
def test_dead_worker_does_not_take_other_groups_down(tmp_path):
    # the cow's first cell is held running while the other worker dies (a meeting point, not a nap)
    hold = tmp_path / "hold"
    hold.mkdir()
    cfg, plan = _plan(_config(tmp_path, DIE % f"kill, hold: '{hold}'", models=TWO_MODELS))
    rows = _execute_with_deadline(plan, cfg, jobs=2)
    assert (hold / "held").exists()  # the cow's cell was held in the first pool ...
    assert len(list(hold.glob("ticket-*"))) == 2  # ... and passed when its group ran again, alone
    cow = [r for r in rows if r["model"] == "pymeshlab:cow"]
    assert [r["status"] for r in cow] == ["ok"] * 3, [r.get("error") for r in cow]


@needs_fork
def test_dead_worker_rows_name_the_method_setting(tmp_path):
    cfg, plan = _plan(_config(tmp_path, DIE % "exit", models=TWO_MODELS))
    rows = _execute_with_deadline(plan, cfg, jobs=2)
    for r in rows:
        assert r.get("method_label") == "cho2007_mean" and r.get("method_params"), r


# -- writes that fail: the file already there stays intact ------------------------------------------
class _FailingFile(io.StringIO):
    """A text file that accepts ``budget`` characters, then fails like a full disk."""

    def __init__(self, path, budget: int):
        super().__init__()
        self._real = open(path, "w", newline="")
        self._budget = budget

    def write(self, s):
        if len(s) > self._budget:
            self._real.write(s[: self._budget])
            self._real.flush()
            raise OSError(errno.ENOSPC, "No space left on device")
        self._budget -= len(s)
        return self._real.write(s)

    def fileno(self):
        return self._real.fileno()

    def flush(self):
        self._real.flush()

    def close(self):
        self._real.close()
        super().close()

    def __exit__(self, *exc):
        self.close()


@pytest.fixture
def old_csv(tmp_path):
    path = tmp_path / "results.csv"
    results_mod.atomic_write_text(path, "model,rho\ncow,1.0\n")
    return path


def _leftovers(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name != "results.csv")


def test_disk_full_mid_write_keeps_the_old_csv(old_csv, monkeypatch):
    monkeypatch.setattr(results_mod, "open", lambda p, mode="r", **kw: _FailingFile(p, 10), raising=False)
    rows = [{"model": "cow", "rho": 0.5}] * 100
    with pytest.raises(OSError, match="No space left on device"):
        results_mod.write_csv(rows, old_csv)
    assert old_csv.read_text() == "model,rho\ncow,1.0\n"
    assert _leftovers(old_csv.parent) == []  # the half-written temporary file is gone


def test_failing_fsync_keeps_the_old_csv(old_csv, monkeypatch):
    def fsync(fd):
        raise OSError(errno.EIO, "Input/output error")

    monkeypatch.setattr(results_mod.os, "fsync", fsync)
    with pytest.raises(OSError, match="Input/output error"):
        results_mod.atomic_write_text(old_csv, "new text\n")
    assert old_csv.read_text() == "model,rho\ncow,1.0\n" and _leftovers(old_csv.parent) == []


def test_read_only_rename_keeps_the_old_csv(old_csv, monkeypatch):
    def replace(src, dst):
        raise OSError(errno.EROFS, "Read-only file system")

    monkeypatch.setattr(results_mod.os, "replace", replace)
    with pytest.raises(OSError, match="Read-only file system"):
        results_mod.write_manifest(old_csv, {}, "", Path("c.yaml"), {}, {})
    assert old_csv.read_text() == "model,rho\ncow,1.0\n" and _leftovers(old_csv.parent) == []


def test_run_that_cannot_write_keeps_the_previous_results(tmp_path, monkeypatch, capsys):
    out = tmp_path / "out"
    cfg = _config(tmp_path, "[{name: none}]")
    assert main(["run", str(cfg), "--out", str(out), "--quiet"]) == 0
    before = (out / "results.csv").read_bytes()
    monkeypatch.setattr(results_mod, "open", lambda p, mode="r", **kw: _FailingFile(p, 50), raising=False)
    assert main(["run", str(cfg), "--out", str(out), "--quiet"]) == 2  # one line, no traceback
    assert "No space left on device" in capsys.readouterr().err.strip().splitlines()[-1]
    assert (out / "results.csv").read_bytes() == before
    assert not [p for p in out.iterdir() if ".tmp" in p.name]


@pytest.mark.parametrize("suffix", [".off", ".obj", ".ply", ".stl"])
def test_save_mesh_failure_keeps_the_old_file(suffix, tmp_path, monkeypatch):
    old = load_mesh(SMALL)
    path = save_mesh(old, tmp_path / f"mesh{suffix}")
    before = path.read_bytes()

    def half_text(v, f, p, sfx):
        Path(p).write_text("OFF\n3 1 0\n0 0")
        raise OSError(errno.ENOSPC, "No space left on device")

    def half_bytes(self, data):
        with open(self, "wb") as fh:
            fh.write(data[: len(data) // 2])
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(mesh_mod, "write_text_mesh", half_text)  # as watermark.mesh calls it
    monkeypatch.setattr(Path, "write_bytes", half_bytes)
    moved = old.with_vertices(old.vertices * 2)
    with pytest.raises(OSError, match="No space left on device"):
        save_mesh(moved, path)
    monkeypatch.undo()
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == [path.name]
    assert load_mesh(path).n_vertices == old.n_vertices
