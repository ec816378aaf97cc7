"""Issue 12: methods and attacks from outside the repository, through the one loader.

- the built-ins come from meshmark's own entry points, with their origin;
- a broken plugin is one warning and the rest loads; one name twice is an error naming both;
- ``plugins:`` in a config (a ``.py`` file) registers a method and an attack in the parent, in
  local workers and on Dask workers (the file's text travels with the task: the file is deleted
  before the workers start), with the same CSV for ``--jobs 1``, ``--jobs 2`` and Dask;
- an example plugin package installed with ``pip install -e`` is listed with its distribution's
  name and version and runs in a sweep with ``--jobs 2`` and on a Dask LocalCluster, the same CSV.
"""
from __future__ import annotations

import csv
import io
import os
import subprocess
import sys
import warnings
from importlib import metadata
from pathlib import Path

import pytest

from attacks.registry import ATTACKS, get_attack
from bench.cli import main
from bench.sweep.config import load_config
from bench.sweep.results import TIMING_COLUMNS, rows_to_csv
from bench.sweep.runner import make_plan
from bench.sweep.driver import execute
from watermark import plugins
from watermark.base import METHODS, ORIGINS, Method, get_method, list_methods, register_method
from watermark.errors import ConfigError

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "meshmark-example-plugin"
VENV_BIN = Path(sys.executable).parent

PLUGIN_FILE = '''
"""A plugin file named by a config: one method, one attack."""
import numpy as np

from attacks.registry import attack
from watermark.base import Method, register_method, score_bits, payload_from_key, key_rng
from watermark.params import Param


@register_method
class OffsetMethod(Method):
    """Zero-knowledge toy: the payload bits as the signs of the first n_bits vertices' x offsets."""
    name = "test_offset"
    summary = "test plugin method"
    blind = False
    params = (Param("n_bits", "int", 8, "bits", low=1, high=64),
              Param("step", "float", 1e-4, "offset (diagonals)", low=0, low_open=True))

    def embed(self, mesh, key, payload=None, **params):
        p = self.validate(params)
        bits = payload_from_key(key, p["n_bits"])
        ids = key_rng(key, 3).permutation(mesh.n_vertices)[:p["n_bits"]]
        v = mesh.vertices.copy()
        v[ids, 0] += (2.0 * bits - 1) * p["step"] * mesh.bbox_diagonal
        return mesh.with_vertices(v), {"method": self.name, "key": int(key), "payload": bits.tolist(), "params": p}

    def extract(self, tested, record, original=None):
        p = self.validate(record["params"])
        ids = key_rng(int(record["key"]), 3).permutation(original.n_vertices)[:p["n_bits"]]
        bits = (tested.vertices[ids, 0] - original.vertices[ids, 0] > 0).astype(int)
        return score_bits(record["payload"], bits, 0.5)


@attack("test_shift_x", family="test", random=True,
        params=(Param("amplitude", "float", 1e-4, "shift (diagonals)", low=0),))
def test_shift_x(mesh, rng, amplitude):
    """Shift every x by U[-A, A] diagonals."""
    v = mesh.vertices.copy()
    v[:, 0] += rng.uniform(-amplitude, amplitude, len(v)) * mesh.bbox_diagonal
    return mesh.with_vertices(v)
'''

CONFIG = """\
name: plugin-{tag}
seed: 3
trials: 2
plugins: [{plugin}]
models: [pymeshlab:cow]
methods:
  - name: {method}
  - name: cho2007_mean
    params: {{n_bits: 16}}
keys: 2
attacks:
  - name: none
  - name: {attack}
    levels: {{amplitude: [0.00005, 0.002]}}
metrics: [mrms]
attack_metrics: []
null_runs: {{wrong_keys: 1}}
plots: false
"""


def _strip_timing(text: str) -> list[dict]:
    rows = list(csv.DictReader(io.StringIO(text)))
    for r in rows:
        for c in TIMING_COLUMNS:
            r.pop(c, None)
    return rows


# -- the loader ----------------------------------------------------------------------------------------
def test_builtins_come_from_entry_points_with_their_origin():
    eps = {ep.name: ep for ep in metadata.entry_points(group=plugins.METHOD_GROUP)}
    assert {"average_normal", "cho2007_mean", "cho2007_variance", "command"} <= set(eps)
    listed = {m.name: str(o) for m, o in list_methods()}
    for name in ("average_normal", "cho2007_mean", "cho2007_variance", "command"):
        assert listed[name] == "built-in"
        cls = eps[name].load()
        assert type(get_method(name)) is cls  # the entry point names the very class registered
    families = {ep.name for ep in metadata.entry_points(group=plugins.ATTACK_GROUP)}
    assert {"geometry", "noise", "smoothing", "resampling", "subdivision", "cropping", "chain"} <= families
    assert str(get_attack("noise_uniform").origin) == "built-in"


def test_a_plugin_file_importing_a_builtin_first_leaves_it_built_in(tmp_path):
    # in a fresh process the plugin file is the first to import watermark.cho2007 (to subclass it):
    # Cho 2007 stays built-in, only the subclass is the plugin's
    plugin = tmp_path / "sub.py"
    plugin.write_text("from watermark.cho2007 import ChoMean\nfrom watermark.base import register_method\n\n"
                      "@register_method\nclass SubCho(ChoMean):\n    name = 'sub_cho'\n")
    code = ("import watermark\nfrom watermark.plugins import ensure_plugins, plugin_sources\n"
            f"ensure_plugins(plugin_sources([{str(plugin)!r}], '/'))\n"
            "from watermark.base import list_methods\n"
            "print('\\n'.join(f'{m.name}={o}' for m, o in list_methods()))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.splitlines()
    assert "cho2007_mean=built-in" in out and "cho2007_variance=built-in" in out, out
    assert f"sub_cho=plugin {plugin}" in out, out


def test_one_name_twice_is_an_error_naming_both():
    class Impostor(Method):
        name = "cho2007_mean"

    with pytest.raises(plugins.DuplicateNameError) as err:
        register_method(Impostor)
    msg = str(err.value)
    assert "cho2007_mean" in msg and "built-in" in msg and __name__ in msg
    assert type(METHODS["cho2007_mean"]).__name__ == "ChoMean" and str(ORIGINS["cho2007_mean"]) == "built-in"
    register_method(type(METHODS["cho2007_mean"]))  # the same class again: no error, nothing changes


def test_a_broken_plugin_is_one_warning_and_the_rest_loads(monkeypatch):
    group = "meshmark.test-broken"
    eps = [metadata.EntryPoint("broken", "no_such_module_for_meshmark_tests:Thing", group),
           metadata.EntryPoint("fine", "watermark.cho2007:ChoMean", group)]
    monkeypatch.setattr(plugins.metadata, "entry_points", lambda group=None: eps if group == "meshmark.test-broken" else [])
    seen = []
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        plugins.load_group(group, lambda obj, origin: seen.append(obj))
    lines = [str(w.message) for w in caught if issubclass(w.category, plugins.PluginWarning)]
    assert len(lines) == 1 and "broken" in lines[0] and "ModuleNotFoundError" in lines[0]
    assert "\n" not in lines[0]
    assert [c.__name__ for c in seen] == ["ChoMean"]


def test_cli_lists_origins(capsys):
    assert main(["methods"]) == 0
    out = capsys.readouterr().out
    assert "average_normal  (non-blind; built-in)" in out and "command  (blind: a parameter; built-in)" in out
    assert main(["attacks"]) == 0
    assert "noise_uniform  (family noise, random; built-in)" in capsys.readouterr().out


# -- plugins: in a config ------------------------------------------------------------------------------
@pytest.fixture()
def plugin_config(tmp_path):
    (tmp_path / "my_plugin.py").write_text(PLUGIN_FILE)
    cfg = tmp_path / "plugin.yaml"
    cfg.write_text(CONFIG.format(tag="file", plugin="my_plugin.py", method="test_offset", attack="test_shift_x"))
    yield cfg
    for name in ("test_offset",):
        METHODS.pop(name, None)
        ORIGINS.pop(name, None)
    ATTACKS.pop("test_shift_x", None)
    for mod in [m for m in sys.modules if m.startswith("meshmark_plugin_my_plugin_")]:
        del sys.modules[mod]
        plugins._IMPORTED.pop(mod, None)


@pytest.mark.slow
def test_config_plugin_file_same_csv_for_jobs_1_2_and_dask(plugin_config, tmp_path):
    pytest.importorskip("distributed")
    cfg, _ = load_config(plugin_config)  # imports the plugin before validating the names
    assert str(ORIGINS["test_offset"]).startswith("plugin ") and get_attack("test_shift_x").family == "test"
    plan = make_plan(cfg, plugin_config)
    (tmp_path / "my_plugin.py").unlink()  # the workers get the file's text with the plan, not its path
    texts = {}
    for label, jobs, engine in (("jobs1", 1, None), ("jobs2", 2, None), ("dask", 2, "dask")):
        rows = execute(plan, cfg, jobs, progress=False, executor=engine)
        texts[label] = rows_to_csv(rows)
    rows1 = _strip_timing(texts["jobs1"])
    assert rows1 == _strip_timing(texts["jobs2"]) == _strip_timing(texts["dask"])
    assert all(r["status"] == "ok" for r in rows1), [r["error"] for r in rows1 if r["status"] != "ok"]
    h1 = [r for r in rows1 if r["hypothesis"] == "h1" and r["method"] == "test_offset"]
    clean = [r for r in h1 if r["attack"] in ("none",) or '"amplitude":5e-05' in r["level"]]
    assert clean and all(float(r["ber"]) == 0.0 for r in clean)  # shifts below the step keep every bit
    assert any(float(r["ber"]) > 0 for r in h1 if '"amplitude":0.002' in r["level"])


def test_config_plugin_errors_name_the_config(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text(CONFIG.format(tag="bad", plugin="no_such_plugin_module_x", method="cho2007_mean",
                                 attack="noise_uniform"))
    with pytest.raises(ConfigError) as err:
        load_config(bad)
    msg = str(err.value)
    assert str(bad) in msg and "plugins.0" in msg and "no_such_plugin_module_x" in msg and "every worker" in msg
    missing = tmp_path / "missing.yaml"
    missing.write_text(CONFIG.format(tag="m", plugin="gone.py", method="cho2007_mean", attack="noise_uniform"))
    assert main(["run", str(missing), "--out", str(tmp_path / "o"), "--quiet"]) == 2


# -- an installed plugin package -----------------------------------------------------------------------
@pytest.fixture(scope="module")
def installed_example():
    pip = [sys.executable, "-m", "pip", "install", "--quiet", "--no-deps", "--no-build-isolation", "-e", str(EXAMPLE)]
    done = subprocess.run(pip, capture_output=True, text=True)
    if done.returncode != 0:  # no setuptools >= 64 in this environment: let pip fetch a build backend
        done = subprocess.run([a for a in pip if a != "--no-build-isolation"], capture_output=True, text=True)
    if done.returncode != 0:
        pytest.skip(f"pip could not install the example plugin: {done.stderr.strip().splitlines()[-1:]}")
    yield
    subprocess.run([sys.executable, "-m", "pip", "uninstall", "--quiet", "-y", "meshmark-example-plugin"],
                   capture_output=True, text=True)


def _meshmark(*args, cwd=None):
    env = dict(os.environ)
    return subprocess.run([str(VENV_BIN / "meshmark"), *args], capture_output=True, text=True, cwd=cwd, env=env)


@pytest.mark.slow
def test_installed_plugin_is_listed_with_its_distribution(installed_example):
    methods = _meshmark("methods")
    assert methods.returncode == 0, methods.stderr
    assert "example_radial  (non-blind; meshmark-example-plugin 0.1.0)" in methods.stdout
    assert "average_normal  (non-blind; built-in)" in methods.stdout
    attacks = _meshmark("attacks")
    assert "example_jitter  (family example, random; meshmark-example-plugin 0.1.0)" in attacks.stdout
    assert "PluginWarning" not in methods.stderr + attacks.stderr


@pytest.mark.slow
def test_installed_plugin_sweep_jobs2_and_dask_same_csv(installed_example, tmp_path):
    pytest.importorskip("distributed")
    cfg = tmp_path / "example.yaml"
    cfg.write_text(CONFIG.format(tag="pkg", plugin="", method="example_radial", attack="example_jitter")
                   .replace("plugins: []\n", ""))
    texts = []
    for extra in (["--jobs", "2"], ["--jobs", "2", "--fresh"]):
        out = tmp_path / f"out{len(texts)}"
        if texts:  # the second run on a Dask LocalCluster
            cfg.write_text(cfg.read_text() + "executor: dask\n")
        done = _meshmark("run", str(cfg), "--out", str(out), "--quiet", *extra)
        assert done.returncode == 0, done.stderr
        texts.append((out / "results.csv").read_text())
    a, b = (_strip_timing(t) for t in texts)
    assert a == b and len(a) == 2 * 2 * (1 + 2 * 2) * 2  # methods x keys x (none + 2 levels x 2 trials) x (h1 + wrong key)
    radial = [r for r in a if r["method"] == "example_radial" and r["hypothesis"] == "h1"]
    assert all(r["status"] == "ok" for r in radial) and radial[0]["attack"] == "none" and radial[0]["ber"] == "0.0"


def test_cli_plugin_option_embeds_and_extracts_with_a_file_plugin(plugin_config, tmp_path, capsys):
    plugin = str(tmp_path / "my_plugin.py")
    assert main(["methods", "--plugin", plugin]) == 0
    assert f"test_offset  (non-blind; plugin {plugin})" in capsys.readouterr().out
    wm = tmp_path / "wm.ply"
    assert main(["embed", "pymeshlab:cow", "--method", "test_offset", "--key", "9", "--out", str(wm),
                 "--plugin", plugin]) == 0
    capsys.readouterr()
    assert main(["extract", str(wm), "--record", str(tmp_path / "wm.json"), "--original", "pymeshlab:cow",
                 "--plugin", plugin]) == 0
    import json

    res = json.loads(capsys.readouterr().out)
    assert res["ber"] == 0.0 and res["rho"] == 1.0
    assert main(["methods", "--plugin", str(tmp_path / "absent.py")]) == 2
