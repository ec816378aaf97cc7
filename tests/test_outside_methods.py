"""Issue 35, items 2 and 5: outside methods are checked by what they promise and ranked from what
the run recorded.

Two test-only methods in a plugin file (``tests/data/plugins/outside_methods.py``, not built-ins):
a zero-bit correlation method whose detector resamples (it reads rho ~ 1/sqrt(1 + 0.2^2) = 0.981
from its own mesh, never 1) and a blind multi-bit QIM method.

- the self-check criterion: ``exact`` refuses the resampling detector with a message that names
  the criterion and suggests ``selfcheck: detect`` (the mark is detected, p tiny); ``detect`` lets
  it through, and still refuses a mark that is not detected; ``off`` skips; the config's
  ``selfcheck:`` overrides the method's declaration per entry, in a sweep, and is recorded;
- ``meshmark embed --selfcheck``;
- the manifest records each setting's declared properties, and the leaderboard ranks the blind
  plugin method in the blind track with the plugin gone from the registry.
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import trimesh

from bench.api import run
from bench.cli import main as cli_main
from watermark import base
from watermark.base import get_method
from watermark.errors import ConfigError, EmbeddingError
from watermark.mesh import Mesh, save_mesh
from watermark.plugins import ensure_plugins, plugin_sources
from watermark.selfcheck import check_embedding

PLUGIN = Path(__file__).resolve().parent / "data" / "plugins" / "outside_methods.py"
JITTER_RHO = 1 / math.sqrt(1 + 0.2 ** 2)  # corr(w, w + 0.2 z) for w = +-1, z ~ N(0, 1)


@pytest.fixture(scope="module")
def plugin():
    ensure_plugins(plugin_sources([str(PLUGIN)], PLUGIN.parent))
    return PLUGIN


@pytest.fixture(scope="module")
def ellipsoid(tmp_path_factory):
    """A 642-vertex ellipsoid (no symmetry a radial mark cares about), as a float64 PLY."""
    t = trimesh.creation.icosphere(subdivisions=3)
    mesh = Mesh(np.asarray(t.vertices, dtype=np.float64) * [1.0, 0.8, 0.6], np.asarray(t.faces, dtype=np.int64))
    path = save_mesh(mesh, tmp_path_factory.mktemp("mesh") / "ellipsoid.ply")
    return mesh, path


def _one_line(text: str) -> None:
    assert text.strip() and "\n" not in text.strip() and "Traceback" not in text


def test_the_resampling_detector_reads_its_own_mark_inexactly(plugin, ellipsoid):
    mesh, _ = ellipsoid
    m = get_method("test_resampled_corr")
    wm, rec = m.embed(mesh, 3)
    r = m.extract(wm, rec, mesh)
    assert abs(r.rho - JITTER_RHO) < 0.01 and r.rho < 0.999
    assert r.detected and r.p_value < 1e-100  # erfc(0.98 sqrt(321)) / 2


def test_exact_refuses_it_and_points_to_detect(plugin, ellipsoid):
    mesh, _ = ellipsoid
    m = get_method("test_resampled_corr")
    assert m.selfcheck == "exact"  # it declares nothing: the default
    wm, rec = m.embed(mesh, 3)
    with pytest.raises(EmbeddingError) as err:
        check_embedding(m, mesh, wm, rec)
    msg = str(err.value)
    _one_line(msg)
    assert "self-check (exact: rho 1 and BER 0) failed" in msg and "selfcheck: detect" in msg
    assert "detected" in msg and "too small" not in msg


def test_detect_passes_it_refuses_an_undetected_mark_and_off_skips(plugin, ellipsoid):
    mesh, _ = ellipsoid
    m = get_method("test_resampled_corr")
    wm, rec = m.embed(mesh, 3)
    check_embedding(m, mesh, wm, rec, criterion="detect")
    check_embedding(m, mesh, wm, rec, storage="float32", criterion="detect")
    wrong = dict(rec, key=4)  # another key's signs: rho ~ 0, not detected
    assert not m.extract(wm, wrong, mesh).detected
    with pytest.raises(EmbeddingError) as err:
        check_embedding(m, mesh, wm, wrong, criterion="detect")
    msg = str(err.value)
    _one_line(msg)
    assert "self-check (detect: detected at the method's threshold with p < 0.001) failed" in msg
    assert "not detected" in msg and "selfcheck: detect" not in msg
    check_embedding(m, mesh, wm, wrong, criterion="off")  # no read-back at all


def test_detect_needs_a_p_value(plugin, ellipsoid):
    mesh, _ = ellipsoid

    class NoP(type(get_method("test_resampled_corr"))):
        name = "test_resampled_corr_nop"
        selfcheck = "detect"

        def extract(self, tested, record, original=None):
            r = super().extract(tested, record, original)
            r.p_value = None
            return r

    m = NoP()
    wm, rec = m.embed(mesh, 3)
    with pytest.raises(EmbeddingError, match="no p-value"):
        check_embedding(m, mesh, wm, dict(rec, method=m.name))


def _config(plugin, path, methods, **extra) -> dict:
    return {"name": "outside", "plugins": [str(plugin)], "models": [str(path)], "methods": methods, "keys": [1, 2],
            "attacks": [{"name": "none"}, {"name": "noise_uniform", "levels": {"amplitude": [0.0005]}}],
            "metrics": ["mrms"], "attack_metrics": ["mrms"], "plots": False, **extra}


def test_a_sweep_runs_it_under_detect_and_records_each_settings_criterion(plugin, ellipsoid, tmp_path):
    _, path = ellipsoid
    cfg = _config(plugin, path, [{"name": "test_resampled_corr", "label": "detect", "selfcheck": "detect"},
                                 {"name": "test_resampled_corr", "label": "exact"},
                                 {"name": "test_resampled_corr", "label": "off", "selfcheck": "off"}])
    res = run(cfg, out=tmp_path / "run", jobs=1)
    by = {lb: [r for r in res.rows if r["method_label"] == lb] for lb in ("detect", "exact", "off")}
    assert len(by["detect"]) == 4 and all(r["status"] == "ok" for r in by["detect"] + by["off"])
    assert all(abs(r["rho"] - JITTER_RHO) < 0.02 for r in by["detect"] if r["attack"] == "none")
    assert all(r["status"] == "error" and "self-check (exact" in r["error"] and "selfcheck: detect" in r["error"]
               for r in by["exact"])
    manifest = json.loads((tmp_path / "run" / "manifest.json").read_text())
    settings = {s["label"]: s for s in manifest["settings"]}
    assert {lb: s["selfcheck"] for lb, s in settings.items()} == {"detect": "detect", "exact": "exact", "off": "off"}
    assert settings["detect"]["selfcheck_p_max"] == 1e-3 and "selfcheck_p_max" not in settings["exact"]
    s = settings["detect"]
    assert (s["blind"], s["payload"], s["payload_bits"], s["capacity_unit"]) == (False, "zero-bit", 0, "vertices")
    assert s["origin"]["kind"] == "plugin file" and s["origin"]["source"] == f"plugin {PLUGIN}"
    assert s["origin"]["sha256"] == __import__("hashlib").sha256(PLUGIN.read_bytes()).hexdigest()
    report = (tmp_path / "run" / "report.md").read_text()
    assert "Settings as declared" in report and "| detect |" in report
    assert "zero-bit (642 vertices)" in report  # the declared unit, the ellipsoid's vertices
    # the report takes the unit from the manifest, not from the method: another unit there shows
    for s in manifest["settings"]:
        s["capacity_unit"] = "spectral modes"
    (tmp_path / "run" / "manifest.json").write_text(json.dumps(manifest))
    assert cli_main(["report", str(tmp_path / "run"), "--no-plots"]) == 0
    again = (tmp_path / "run" / "report" / "report.md").read_text()
    assert "zero-bit (642 spectral modes)" in again and "642 vertices" not in again


def test_config_selfcheck_is_validated_with_file_and_key(plugin, ellipsoid):
    _, path = ellipsoid
    cfg = _config(plugin, path, [{"name": "test_resampled_corr", "selfcheck": "roughly"}])
    with pytest.raises(ConfigError) as err:
        run(cfg, config_path="conf.yaml")
    assert str(err.value).startswith("conf.yaml: methods.0.selfcheck: ")
    assert "exact" in str(err.value) and "detect" in str(err.value)


def test_cli_embed_selfcheck_option(plugin, ellipsoid, tmp_path, capsys):
    _, path = ellipsoid
    out = tmp_path / "wm.ply"
    args = ["embed", str(path), "--plugin", str(plugin), "--method", "test_resampled_corr", "--key", "3", "--out", str(out)]
    capsys.readouterr()
    assert cli_main(args) == 2
    err = capsys.readouterr().err
    _one_line(err)
    assert "selfcheck: detect" in err and not out.exists() and not out.with_suffix(".json").exists()
    assert cli_main(args + ["--selfcheck", "exact"]) == 2 and not out.exists()
    assert cli_main(args + ["--selfcheck", "detect"]) == 0 and out.exists()
    out.unlink()
    assert cli_main(args + ["--no-check"]) == 0 and out.exists()


def test_a_blind_file_plugin_ranks_in_the_blind_track_without_the_plugin(plugin, ellipsoid, tmp_path, monkeypatch):
    """The leaderboard reads blindness from the manifest: with the plugin's methods gone from the
    registry (as in a process that never loaded the file) the blind QIM setting still ranks in
    the blind multi-bit track, and its rendering says why it cannot be made."""
    from bench.report.leaderboard import read_source, renderings, leagues, write_leaderboard

    _, path = ellipsoid
    cfg = _config(plugin, path, [{"name": "test_radial_qim", "label": "qim", "params": {"n_bits": 8}},
                                 {"name": "test_radial_qim", "label": "qim-coarse", "params": {"n_bits": 8, "step": 4e-3}}])
    res = run(cfg, out=tmp_path / "run", jobs=1)
    assert res.n_errors == 0
    for name in ("test_radial_qim", "test_resampled_corr"):
        monkeypatch.delitem(base.METHODS, name)
    (lg,) = leagues([read_source(tmp_path / "run")])
    assert set(lg.ranking["track"]) == {"blind, multi-bit (score BER)"} and set(lg.ranking["blind"]) == {"yes"}
    assert sorted(lg.ranking["rank"]) == [1, 1]  # both read every bit back: the test does not separate them
    note = next(n for n in lg.notes if n.startswith("Settings as declared"))
    assert "qim: blind, multi-bit, capacity in bits, self-check exact, plugin file outside_methods.py" in note
    items = renderings(lg)
    assert items and all("not loaded in this process" in i["error"] and "--plugin" in i["error"] for i in items)
    md = write_leaderboard([tmp_path / "run"], tmp_path / "lb", formats=("md",))[0].read_text()
    assert "blind, multi-bit" in md and "blindness unknown" not in md
    # an old manifest (no settings): the registry is the fallback, and the plugin is not in it
    manifest = json.loads((tmp_path / "run" / "manifest.json").read_text())
    del manifest["settings"]
    (tmp_path / "run" / "manifest.json").write_text(json.dumps(manifest))
    (old,) = leagues([read_source(tmp_path / "run")])
    assert set(old.ranking["blind"]) == {"unknown (not installed)"}
