"""Issue 35, items 6-7: ``meshmark check`` (bench.conformance) and the pre-flight of ``meshmark run``.

The methods under check are the test methods of ``tests/data/check_methods.py``, each written to
break one contract (a keyless, a non-deterministic, a hash-seeded and a "safety divisor" method)
beside a well-behaved one; the meshes are the check's own small blobs, written as PLY files.
"""
from __future__ import annotations

import json
import socket
from pathlib import Path

import pytest

from bench.cli import main
from bench.conformance import KEY, Subject, cheap_checks, check_method, preflight
from bench.conformance.checks import check_calibration, check_determinism, check_readback, check_record_contract
from bench.conformance.probes import blob, no_network, second_process_answer, start_second_process
from watermark.base import get_method
from watermark.mesh import load_mesh, save_mesh
from watermark.plugins import ensure_plugins, plugin_sources

PLUGIN = str(Path(__file__).parent / "data" / "check_methods.py")
#: a zero-bit detector that resamples (reads rho ~ 0.98 from its own mesh), from the self-check's tests
OUTSIDE = str(Path(__file__).parent / "data" / "plugins" / "outside_methods.py")


@pytest.fixture(scope="module")
def blobs(tmp_path_factory):
    """Two small test meshes as files (2562 and 642 vertices) and the methods of PLUGIN and OUTSIDE
    registered (unregistered afterwards: other tests compare the registry with `meshmark methods`)."""
    import sys

    from watermark import plugins
    from watermark.base import METHODS, ORIGINS

    before = set(METHODS)
    sources = plugin_sources([PLUGIN, OUTSIDE], Path.cwd())
    ensure_plugins(sources)
    folder = tmp_path_factory.mktemp("blobs")
    yield [str(save_mesh(blob(sub), folder / f"blob{sub}.ply")) for sub in (4, 3)]
    for name in set(METHODS) - before:
        METHODS.pop(name)
        ORIGINS.pop(name, None)
    for src in sources:
        sys.modules.pop(src.module_name, None)
        plugins._IMPORTED.pop(src.module_name, None)


def subject(name: str, mesh_path: str) -> Subject:
    return Subject(get_method(name), {}, KEY, load_mesh(mesh_path))


@pytest.mark.slow  # the whole check, with its second process
def test_a_well_behaved_method_passes_every_check(blobs, capsys):
    rc = main(["check", "ck_good", "--plugin", PLUGIN, "--model", *blobs, "--json"])
    verdict = json.loads(capsys.readouterr().out)
    assert {c["name"]: c["status"] for c in verdict["checks"]} == {name: "pass" for name in (
        "embed", "determinism", "key dependence", "record contract", "read-back", "invariance", "false positives",
        "calibration", "smallest mesh", "network", "time and memory")}
    assert "in a second process" in verdict["checks"][1]["detail"]
    assert verdict["verdict"] == "pass" and rc == 0


def test_a_keyless_method_fails_key_dependence(blobs, capsys):
    """ck_keyless marks and reads with key 0 whatever the key: with the payload fixed, two keys give
    the same bytes, and every wrong key reads the payload (BER 0). A fail, not a warning: the
    leaderboard's wrong-key null rows would all detect."""
    rc = main(["check", "ck_keyless", "--plugin", PLUGIN, "--model", blobs[0], "--json"])
    checks = {c["name"]: c for c in json.loads(capsys.readouterr().out)["checks"]}
    assert rc == 1
    assert checks["key dependence"]["status"] == "fail"
    assert "mark the same mesh" in checks["key dependence"]["detail"]
    assert "6 of 6 wrong keys detect" in checks["key dependence"]["detail"]
    assert checks["determinism"]["status"] == "pass"  # it is deterministic: only the key contract is broken


def test_a_method_drawing_from_an_unseeded_generator_fails_determinism(blobs):
    checks = {c.name: c for c in cheap_checks(subject("ck_random", blobs[0]))}
    assert checks["determinism"].status == "fail"
    assert "in the same process" in checks["determinism"].detail
    assert checks["record contract"].status == "pass" and checks["key dependence"].status == "pass"


def test_a_method_seeded_by_the_string_hash_fails_in_the_second_process(blobs, tmp_path):
    """Same bytes twice in one process (one hash seed), other bytes in a process with its own."""
    s = subject("ck_hashed", blobs[1])
    s.marked, s.record = s.embed(s.mesh)
    assert check_determinism(s).status == "pass"
    proc = start_second_process(tmp_path, s.mesh, "ck_hashed", KEY, {}, plugin_sources([PLUGIN], Path.cwd()))
    answer = second_process_answer(proc)
    result = check_determinism(s, answer)
    assert result.status == "fail" and "second process" in result.detail


def test_the_second_process_embeds_the_same_bytes_as_this_one(blobs, tmp_path):
    s = subject("ck_good", blobs[1])
    s.marked, s.record = s.embed(s.mesh)
    answer = second_process_answer(start_second_process(tmp_path, s.mesh, "ck_good", KEY, {},
                                                        plugin_sources([PLUGIN], Path.cwd())))
    from bench.conformance.probes import mesh_digest

    assert answer["mesh"] == mesh_digest(s.marked)


def test_a_strength_that_lowers_the_distortion_fails_the_calibration_check(blobs):
    """ck_divisor embeds with strength 0.0025 / alpha: d_MRMS falls as alpha grows; ck_good (the same
    code with alpha as the strength) passes."""
    bad = check_calibration(subject("ck_divisor", blobs[0]), "alpha")
    assert bad.status == "fail" and "does not grow with alpha" in bad.detail and "calibrate.param" in bad.detail
    assert check_calibration(subject("ck_good", blobs[0]), "alpha").status == "pass"
    assert check_calibration(subject("ck_good", blobs[0]), "no_such").status == "skip"


@pytest.mark.parametrize("extra, expect", [
    ({"source": "/home/someone/mesh.ply"}, "absolute path"),
    ({"seed": KEY}, "holds the key"),
    ({"note": f"key={KEY}"}, "holds the key"),
])
def test_the_record_contract_finds_paths_and_copies_of_the_key(blobs, extra, expect):
    s = subject("ck_good", blobs[1])
    s.marked, record = s.embed(s.mesh)
    s.record = dict(record, **extra)
    result = check_record_contract(s)
    assert result.status == "fail" and expect in result.detail
    s.record = {k: v for k, v in record.items() if k != "payload"}
    assert "lacks 'payload'" in check_record_contract(s).detail


def test_the_network_guard_refuses_and_records_a_connection():
    attempts = []
    with no_network(attempts):
        with pytest.raises(OSError, match="network access refused"):
            socket.create_connection(("127.0.0.1", 9), timeout=1)
    assert len(attempts) == 1 and "127.0.0.1" in attempts[0]
    a, b = socket.socketpair()  # local sockets work, inside and after the block
    with a, b:
        with no_network(attempts):
            a.sendall(b"x")
        assert b.recv(1) == b"x"
    assert len(attempts) == 1


@pytest.mark.slow  # the whole check, with its second process
def test_a_method_that_opens_a_connection_fails_the_network_check(blobs):
    verdict = check_method("ck_online", models=[blobs[1]], plugins=[PLUGIN])
    network = verdict.check("network")
    assert network.status == "fail" and "192.0.2.1" in network.detail
    assert verdict.check("determinism").status == "pass" and not verdict.ok


def _config(tmp_path: Path, model: str, method: str) -> Path:
    cfg = tmp_path / "sweep.yaml"
    cfg.write_text(f"name: t\nplugins: [{PLUGIN}]\nmodels: [{model}]\nmethods:\n  - name: {method}\n"
                   f"attacks:\n  - name: none\nplots: false\n")
    return cfg


def test_run_stops_before_the_sweep_on_a_non_deterministic_plugin(blobs, tmp_path, capsys):
    out = tmp_path / "out"
    rc = main(["run", str(_config(tmp_path, blobs[1], "ck_random")), "--out", str(out), "--quiet"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2
    assert err[-1].startswith("meshmark: error: method ck_random") and "'determinism' failed" in err[-1]
    assert not (out / "results.csv").exists() and not (out / "cells").exists()


def test_run_warns_of_a_keyless_plugin_and_runs_it(blobs, tmp_path, capsys):
    # a keyless method is a finding for the null rows and the page, not a reason to refuse the run
    from bench.conformance import ConformanceWarning

    out = tmp_path / "out"
    with pytest.warns(ConformanceWarning, match=r"method ck_keyless: check 'key dependence' failed .* the leaderboard flags it"):
        rc = main(["run", str(_config(tmp_path, blobs[1], "ck_keyless")), "--out", str(out), "--quiet"])
    assert rc == 0, capsys.readouterr().err
    assert (out / "results.csv").read_text().count("\n") == 2  # the header and the one cell


def test_preflight_checks_plugins_and_leaves_built_ins_alone(blobs, tmp_path, monkeypatch):
    from bench.sweep.config import load_sweep_config
    from bench.sweep.runner import make_plan

    import bench.conformance as conformance

    cfg, _, path = load_sweep_config(_config(tmp_path, blobs[1], "cho2007_mean"))
    calls = []
    monkeypatch.setattr(conformance, "cheap_checks", lambda s: calls.append(s.method.name) or [])
    preflight(make_plan(cfg, path))
    assert calls == []  # a built-in is not checked
    cfg, _, path = load_sweep_config(_config(tmp_path, blobs[1], "ck_good"))
    preflight(make_plan(cfg, path))
    assert calls == ["ck_good"]


def test_check_user_errors_are_one_line_and_exit_2(capsys):
    assert main(["check", "no_such_method"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "unknown method 'no_such_method'" in err[0]
    assert main(["check", "cho2007_mean", "--param", "n_bits=0"]) == 2
    assert "n_bits" in capsys.readouterr().err


def test_apply_attack_with_its_arguments_swapped_says_so():
    from attacks import apply_attack
    from watermark.errors import ParameterError

    with pytest.raises(ParameterError, match=r"arguments swapped.*apply_attack\('similarity', mesh"):
        apply_attack(blob(1), "similarity")


def test_the_read_back_row_follows_the_criterion_asked_for(blobs):
    # the resampling detector never reads exactly 1: 'exact' fails with the advice to use 'detect',
    # 'detect' passes (p far below 1e-3 on 2562 vertices), 'off' is not checked
    mesh = load_mesh(blobs[0])
    rows = {}
    for criterion in ("exact", "detect", "off"):
        s = Subject(get_method("test_resampled_corr"), {}, KEY, mesh, selfcheck=criterion)
        s.marked, s.record = s.embed(mesh)
        rows[criterion] = check_readback(s)
    assert rows["exact"].status == "fail" and "selfcheck: detect" in rows["exact"].detail, rows["exact"].detail
    assert rows["detect"].status == "pass" and "'detect' met" in rows["detect"].detail
    assert rows["off"].status == "skip"
    with pytest.raises(Exception, match="use one of exact, detect, off"):
        Subject(get_method("test_resampled_corr"), {}, KEY, mesh, selfcheck="loose").criterion
