"""Issue 16, item 4-5: runs that survive each other and the machine.

- one run per output folder (a lock; a second run exits 2 naming the first; a lock left by a
  killed run is taken over);
- a truncated or garbled cell file is detected by its checksum, reported in one warning line, and
  its cell runs again;
- SIGTERM / SIGINT: finished cells stay stored, the workers stop (no orphan), exit 143 / 130 with
  one line saying how to resume, and a rerun resumes;
- a full disk (ENOSPC) is one clear error and never replaces a good file with half of one;
- names from a config (model, label, attack, family) never leave the output folder.
"""
from __future__ import annotations

import csv
import errno
import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from bench.cli import main
from bench.sweep.results import TIMING_COLUMNS, atomic_write, safe_name
from bench.sweep.store import LOCK_NAME, OutputLock, StoreWarning
from gate import wait_for

VENV_BIN = Path(sys.executable).parent

CONFIG = """\
name: rel
seed: 1
trials: {trials}
models: [pymeshlab:cow]
methods:
  - name: {method}
    params: {{n_bits: 16}}
keys: 1
attacks:
  - name: none
  - name: noise_uniform
    levels: {{amplitude: [0.001]}}
metrics: []
attack_metrics: [{metric}]
plots: false
"""


def _config(tmp_path: Path, trials=2, method="cho2007_mean", metric="", name="rel.yaml") -> Path:
    p = tmp_path / name
    p.write_text(CONFIG.format(trials=trials, method=method, metric=metric))
    return p


def _default_sigint() -> None:
    """In the child: SIGINT to its default, so that Python turns it into KeyboardInterrupt even
    when the suite runs in a background job, which the shell starts with SIGINT ignored (a
    process that starts with SIGINT ignored keeps ignoring it, as nohup intends)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _meshmark(*args, **kw):
    return subprocess.Popen([str(VENV_BIN / "meshmark"), *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, preexec_fn=_default_sigint, **kw)


# -- the lock ------------------------------------------------------------------------------------------
@pytest.mark.slow
def test_a_second_run_on_the_same_folder_is_refused_naming_the_first(tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    holder = subprocess.Popen([sys.executable, "-c", (  # holds the lock until the test kills it
        "import sys; from bench.sweep.store import OutputLock\n"
        f"with OutputLock({str(out)!r}):\n    print('held', flush=True); sys.stdin.read()\n")],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        assert main(["run", str(_config(tmp_path)), "--out", str(out), "--quiet"]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "another meshmark run is writing this folder" in err
        assert f"pid {holder.pid}" in err
        assert not (out / "results.csv").exists()
    finally:
        holder.kill()
        holder.wait()
    # the holder was killed: its lock file stays, with its line; the next run takes it over
    assert f"pid {holder.pid}" in (out / LOCK_NAME).read_text()
    assert main(["run", str(_config(tmp_path)), "--out", str(out), "--quiet"]) == 0
    assert "took over the lock" in capsys.readouterr().err
    assert (out / LOCK_NAME).read_text() == ""  # released at the end


def test_lock_is_exclusive_within_one_process_too(tmp_path):
    with OutputLock(tmp_path):
        with pytest.raises(Exception, match="another meshmark run"):
            with OutputLock(tmp_path):
                pass
    with OutputLock(tmp_path) as again:
        assert again.took_over is None  # released cleanly: nothing to take over


# -- damaged cell files ----------------------------------------------------------------------------------
def test_truncated_and_garbled_cell_files_are_reported_and_rerun(tmp_path, capsys):
    cfg = _config(tmp_path)
    out = tmp_path / "out"
    assert main(["run", str(cfg), "--out", str(out), "--quiet"]) == 0
    before = (out / "results.csv").read_text()
    cells = sorted((out / "cells").glob("*/*.json"))
    assert len(cells) == 3
    cells[0].write_text(cells[0].read_text()[:57])  # truncated
    doc = json.loads(cells[1].read_text())
    doc["rows"][0][doc["columns"].index("ber")] = "0.5"  # garbled, still valid JSON
    cells[1].write_text(json.dumps(doc))
    capsys.readouterr()
    with pytest.warns(StoreWarning) as caught:
        assert main(["run", str(cfg), "--out", str(out), "--quiet"]) == 0
    err = capsys.readouterr().err
    warned = [str(w.message) for w in caught if w.category is StoreWarning]
    assert len(warned) == 2 and all("\n" not in ln for ln in warned) and all(ln.startswith("meshmark: warning: cell file ") for ln in warned)
    assert any("not valid JSON" in ln for ln in warned) and any("checksum" in ln for ln in warned)
    assert "1 cell(s) already in" in err and "ran 2 cell(s)" in err
    assert _no_timing((out / "results.csv").read_text()) == _no_timing(before)


def _no_timing(text: str) -> list[dict]:
    rows = list(csv.DictReader(text.splitlines()))
    for r in rows:
        for c in TIMING_COLUMNS:
            r.pop(c)
    return rows


# -- signals -----------------------------------------------------------------------------------------------
def _children(pid: int) -> set[int]:
    kids = set()
    for task in Path(f"/proc/{pid}/task").glob("*"):
        try:
            kids |= {int(x) for x in (task / "children").read_text().split()}
        except OSError:
            pass
    return kids | {g for k in list(kids) for g in _children(k)}


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


GATE_PLUGIN = Path(__file__).resolve().parent / "gate.py"  # registers test_gate in the meshmark subprocesses
#: the cells of the signal test: instant ones, and ones that take a while (delay, and a metric)
CELL_COSTS = {"instant": (0.0, ""), "slow": (0.5, "mrms")}


def gated_config(tmp_path: Path, pass_first: int, trials: int, delay: float = 0.0, metric: str = "",
                 method: str = "cho2007_mean") -> Path:
    """The reliability config with the test-only gate (tests/gate.py) as its random attack:
    ``pass_first`` gate cells pass, the next one holds its worker until the test opens the gate."""
    cfg = _config(tmp_path, trials=trials, method=method, metric=metric)
    cfg.write_text(cfg.read_text()
                   .replace("name: rel\n", f"name: rel\nplugins: [{str(GATE_PLUGIN)!r}]\n")
                   .replace("  - name: noise_uniform\n    levels: {amplitude: [0.001]}\n",
                            f"  - name: test_gate\n    levels: {{pass_first: {pass_first}, delay: {delay}}}\n"))
    return cfg


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc/self/task").exists(), reason="needs Linux /proc to find the worker processes")
@pytest.mark.parametrize("cost", sorted(CELL_COSTS))
@pytest.mark.parametrize("sig, code", [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_a_signal_stops_the_workers_keeps_the_cells_and_the_rerun_resumes(tmp_path, monkeypatch, sig, code, cost):
    # The gate holds the 4th gate cell, so the signal arrives while a cell runs, however fast the
    # cells are (issue 34: an ungated 151-cell sweep once finished before the signal was sent).
    delay, metric = CELL_COSTS[cost]
    gate = tmp_path / "gate"
    gate.mkdir()
    monkeypatch.setenv("MESHMARK_TEST_GATE", str(gate))
    cfg = gated_config(tmp_path, pass_first=3, trials=20, delay=delay, metric=metric)
    out = tmp_path / "out"
    proc = _meshmark("run", str(cfg), "--out", str(out), "--jobs", "2", "--quiet")
    try:
        wait_for(lambda: any(gate.glob("held-*")) and len(list((out / "cells").glob("*/*.json"))) >= 2,
                 "a cell held at the gate with two cells stored", proc=proc)
        kids = _children(proc.pid)
        assert kids, "the run has no worker processes"
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == code, err
    last = err.strip().splitlines()[-1]
    assert last.startswith(f"meshmark: interrupted by {sig.name}; the finished cells are stored in ")
    assert "run the same command again to resume" in last and "Traceback" not in err
    wait_for(lambda: not [k for k in kids if _alive(k)], "the workers end (no orphan)", timeout=60)
    stored = len(list((out / "cells").glob("*/*.json")))
    assert stored >= 2 and not (out / "results.csv").exists()
    (gate / "open").touch()
    again = subprocess.run([str(VENV_BIN / "meshmark"), "run", str(cfg), "--out", str(out), "--jobs", "2", "--quiet"],
                           capture_output=True, text=True, timeout=600)
    assert again.returncode == 0, again.stderr
    assert f"{stored} cell(s) already in" in again.stderr, again.stderr
    assert f"ran {1 + 20 - stored} cell(s)" in again.stderr, again.stderr


# -- a full disk -------------------------------------------------------------------------------------------
def test_enospc_keeps_the_good_file_and_leaves_no_temporary(tmp_path, monkeypatch):
    good = tmp_path / "results.csv"
    good.write_text("the good file\n")

    def full(fd):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(os, "fsync", full)
    with pytest.raises(OSError) as err:
        atomic_write(good, "x" * 100000)
    assert err.value.errno == errno.ENOSPC
    assert good.read_text() == "the good file\n" and sorted(p.name for p in tmp_path.iterdir()) == ["results.csv"]


def test_enospc_during_a_run_is_one_error_line_and_the_old_csv_stays(tmp_path, monkeypatch, capsys):
    cfg = _config(tmp_path, trials=1)
    out = tmp_path / "out"
    assert main(["run", str(cfg), "--out", str(out), "--quiet", "--jobs", "1"]) == 0
    before = (out / "results.csv").read_bytes()
    capsys.readouterr()
    real = os.fsync
    calls = {"n": 0}

    def fill_up(fd):  # the disk fills up after two more files
        calls["n"] += 1
        if calls["n"] > 2:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        real(fd)

    monkeypatch.setattr(os, "fsync", fill_up)
    assert main(["run", str(cfg), "--out", str(out), "--quiet", "--jobs", "1", "--fresh"]) == 2
    last = capsys.readouterr().err.strip().splitlines()[-1]
    assert last.startswith(f"meshmark: error: {out}") and last.endswith(": No space left on device")
    assert (out / "results.csv").read_bytes() == before
    assert not list(out.rglob(".*.tmp*"))


# -- names from a config ---------------------------------------------------------------------------------
@pytest.mark.parametrize("name", ["../../escape", "/abs/olute", "nul\x00byte", "x" * 5000, "..", ".hidden", ""])
def test_safe_name_never_leaves_the_folder(tmp_path, name):
    part = safe_name(name)
    assert part and "/" not in part and "\x00" not in part and not part.startswith(".") and len(part) <= 49
    p = (tmp_path / f"{part}.png").resolve()
    assert p.parent == tmp_path.resolve()
    assert safe_name(name) == part and (name == "" or safe_name(name + "!") != part)


def test_hostile_labels_and_models_stay_inside_the_output_folder(tmp_path):
    (tmp_path / "sub").mkdir()
    model = tmp_path / "sub" / "..evil name.off"
    from watermark.mesh import load_mesh, save_mesh

    save_mesh(load_mesh("pymeshlab:cow"), model)
    cfg = tmp_path / "hostile.yaml"
    cfg.write_text(f"""\
models: ["sub/..evil name.off"]
methods:
  - name: cho2007_mean
    label: "../../../../tmp/escaped-{os.getpid()}"
    params: {{n_bits: 16}}
attacks: [{{name: none}}, {{name: noise_uniform, levels: {{amplitude: [0.001]}}}}]
metrics: []
attack_metrics: []
save_meshes: true
""")
    out = tmp_path / "out"
    assert main(["run", str(cfg), "--out", str(out), "--quiet"]) == 0
    written = [p for p in tmp_path.rglob("*") if p.is_file()]
    assert all(p.resolve().is_relative_to(tmp_path.resolve()) for p in written)
    assert not Path(f"/tmp/escaped-{os.getpid()}").exists()
    mesh_dirs = [p.name for p in (out / "meshes").iterdir()]
    assert len(mesh_dirs) == 1 and not mesh_dirs[0].startswith(".") and "/" not in mesh_dirs[0]
