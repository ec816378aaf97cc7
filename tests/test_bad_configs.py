"""Issue 8, bad configs: each is refused with one line naming the config file, the key path and
the allowed values, exit status 2, before any work starts (nothing written to the output folder).

Checked twice: ``load_config`` + ``make_plan`` (where the config is validated) and ``meshmark run``
(in-process ``bench.cli.main``, and a few through a real subprocess). Cases that the config code
once did not handle as the issue asks were ``xfail(strict=True)``; they now pass (the
fixes belong to ``bench/sweep/config.py`` / ``bench/sweep/runner.py``; see ``docs/reliability.md``).
"""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from bench.cli import main
from bench.sweep.config import load_config
from bench.sweep.runner import make_plan
from watermark.errors import ConfigError, MeshmarkError

DATA = Path(__file__).resolve().parent / "data"
MESHMARK = Path(sys.executable).with_name("meshmark")

BASE = """\
name: bad
models: [pymeshlab:cow]
methods: [{name: average_normal}]
attacks: [{name: none}]
plots: false
"""


def _with(**replace) -> str:
    """BASE with whole top-level lines replaced (key -> new YAML value) or added."""
    lines = BASE.splitlines()
    out, done = [], set()
    for line in lines:
        key = line.split(":", 1)[0]
        if key in replace:
            out.append(f"{key}: {replace[key]}")
            done.add(key)
        else:
            out.append(line)
    out += [f"{k}: {v}" for k, v in replace.items() if k not in done]
    return "\n".join(out) + "\n"


FIX_NESTED_KEYS = ("bench/sweep/config.py _format_validation: for an extra_forbidden error below the top level, "
                   "list the fields of the nested model (MethodSpec: name, params, label; AttackSpec: "
                   "name, levels)")
FIX_STRICT = ("bench/sweep/config.py _Strict.model_config: add strict=True (pydantic's lax mode turns "
              "true into 1 and '3' into 3)")

# id -> (config text, substrings the one-line message must hold [after the config path])
CASES = {
    "unknown_top_key": (_with(modles="[pymeshlab:bunny]"),
                        ["modles: unknown key; allowed: name, plugins, output, seed, trials, jobs, models, methods"]),
    "unknown_attack": (_with(attacks="[{name: noise_unifrom}]"),
                       ["attacks.0: unknown attack 'noise_unifrom' (did you mean 'noise_uniform'?); known: chain,"]),
    "unknown_method": (_with(methods="[{name: averge_normal}]"),
                       ["methods.0: unknown method 'averge_normal' (did you mean 'average_normal'?); known: "]),
    "unknown_method_param": (_with(methods="[{name: average_normal, params: {alhpa: 0.1}}]"),
                             ["methods.0: method average_normal: unknown parameter 'alhpa' (did you mean "
                              "'alpha'?); known: alpha,"]),
    "unknown_attack_param": (_with(attacks="[{name: noise_uniform, levels: {amplitud: [0.1]}}]"),
                             ["attacks.0: attack noise_uniform: unknown parameter 'amplitud' (did you mean "
                              "'amplitude'?); known: amplitude, fix_boundary"]),
    "unknown_chain_step": (_with(attacks="[{name: chain, levels: {steps: [[{attack: noise_unifrom}]]}}]"),
                           ["attacks.0: attack chain: step 1: unknown attack 'noise_unifrom' (did you mean "
                            "'noise_uniform'?)"]),
    "unknown_metric": (_with(metrics="[mrms, psnr]"),
                       ["metrics: Value error, unknown metric 'psnr'; allowed: mrms, hausdorff, msdm2, msdm"]),
    "wrong_type_seed": (_with(seed="abc"), ["seed: Input should be a valid integer"]),
    "wrong_type_trials": (_with(trials="2.5"), ["trials: Input should be a valid integer"]),
    "wrong_type_models": (_with(models="pymeshlab:cow"), ["models: Input should be a valid list"]),
    "wrong_type_method_name": (_with(methods="[{name: 3}]"), ["methods.0.name: Input should be a valid string"]),
    "wrong_type_params": (_with(methods="[{name: average_normal, params: [0.1]}]"),
                          ["methods.0.params: Input should be a valid dictionary"]),
    "wrong_type_method_param": (_with(methods="[{name: average_normal, params: {alpha: big}}]"),
                                ["methods.0: method average_normal: parameter 'alpha' must be float, got str 'big'"]),
    "wrong_type_level": (_with(attacks="[{name: quantize, levels: {bits: [9.5]}}]"),
                         ["attacks.0: attack quantize: parameter 'bits' must be int, got float 9.5"]),
    "wrong_type_bool_param": (_with(methods="[{name: average_normal, params: {alpha: true}}]"),
                              ["methods.0: method average_normal: parameter 'alpha' must be float, got a boolean"]),
    "out_of_range_level": (_with(attacks="[{name: noise_uniform, levels: {amplitude: [0.001, 2.0]}}]"),
                           ["attacks.0: attack noise_uniform: parameter 'amplitude' = 2.0 is out of range [0, 1]"]),
    "out_of_range_method_param": (_with(methods="[{name: average_normal, params: {alpha: 1.5}}]"),
                                  ["methods.0: method average_normal: parameter 'alpha' = 1.5 is out of range (0, 1]"]),
    "out_of_range_choice": (_with(methods="[{name: average_normal, params: {resample: fast}}]"),
                            ["parameter 'resample' = 'fast' is not one of auto, index, nearest, closest"]),
    "out_of_range_trials": (_with(trials="0"), ["trials: Input should be greater than or equal to 1"]),
    "out_of_range_jobs": (_with(jobs="0"), ["jobs: Input should be greater than or equal to 1"]),
    "out_of_range_keys": (_with(keys="[-1]"), ["keys: Value error, keys must be a non-empty list of non-negative"]),
    "out_of_range_key_count": (_with(keys="0"), ["keys", "a key count must be in [1, 10000]"]),
    "nan_level": (_with(attacks="[{name: noise_uniform, levels: {amplitude: .nan}}]"),
                  ["attacks.0: attack noise_uniform: parameter 'amplitude' must be a finite number"]),
    "empty_methods": (_with(methods="[]"), ["methods: a sweep needs at least one method"]),
    "empty_attacks": (_with(attacks="[]"), ["attacks: List should have at least 1 item"]),
    "empty_models": (_with(models="[]"), ["models: List should have at least 1 item"]),
    "empty_keys": (_with(keys="[]"), ["keys: Value error, keys must be a non-empty list"]),
    "empty_level_axis": (_with(attacks="[{name: noise_uniform, levels: {amplitude: []}}]"),
                         ["attacks.0", "levels: the grid is empty"]),
    "empty_level_list": (_with(attacks="[{name: noise_uniform, levels: []}]"),
                         ["attacks.0", "levels: the grid is empty"]),
    "empty_method_grid": (_with(methods="[{name: average_normal, params: {alpha: []}}]"),
                          ["methods.0", "params: the grid is empty"]),
    "null_attacks": (_with(attacks=""), ["attacks: Input should be a valid list"]),
    "python_object_apply": (BASE + "extra: !!python/object/apply:os.system ['touch {pwned}']\n",
                            ["not valid YAML (only plain YAML is accepted)", "python/object/apply:os.system"]),
    "python_object_new": (BASE + "extra: !!python/object/new:subprocess.Popen [['touch', '{pwned}']]\n",
                          ["not valid YAML (only plain YAML is accepted)", "python/object/new:subprocess.Popen"]),
    "python_name": ("!!python/name:os.system\n", ["not valid YAML", "python/name:os.system"]),
    "python_object_top": ("!!python/object:bench.sweep.config.SweepConfig {name: x}\n",
                          ["not valid YAML", "python/object:bench.sweep.config.SweepConfig"]),
    "invalid_yaml": (BASE + "seed: [1, 2\n", ["not valid YAML (only plain YAML is accepted)"]),
    "not_a_mapping": ("- pymeshlab:cow\n- average_normal\n", ["the config must be a mapping of keys, got list"]),
    "empty_file": ("", ["the config must be a mapping of keys, got NoneType"]),
}

XFAIL = {
    "unknown_nested_method_key": (_with(methods="[{name: average_normal, parms: {alpha: 0.1}}]"),
                                  ["methods.0.parms: unknown key", "allowed: name, params, label"], FIX_NESTED_KEYS),
    "unknown_nested_attack_key": (_with(attacks="[{name: none, level: {}}]"),
                                  ["attacks.0.level: unknown key", "allowed: name, levels"], FIX_NESTED_KEYS),
    "wrong_type_bool_seed": (_with(seed="true"), ["seed", "integer"], FIX_STRICT),
    "wrong_type_string_trials": (_with(trials="'3'"), ["trials", "integer"], FIX_STRICT),
}


def _write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "bad.yaml"
    p.write_text(text.replace("{pwned}", str(tmp_path / "pwned")))
    return p


def _check_message(msg: str, cfg: Path, parts: list[str]):
    assert "\n" not in msg, msg
    assert msg.startswith(f"{cfg}: "), msg
    for part in parts:
        assert part in msg, (part, msg)


def _run(cfg: Path, out: Path, capsys) -> str:
    rc = main(["run", str(cfg), "--out", str(out), "--quiet"])
    err = capsys.readouterr().err
    assert rc == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("meshmark: error: "), err
    assert not out.exists() or list(out.iterdir()) == []
    return lines[0].removeprefix("meshmark: error: ")


@pytest.mark.parametrize("case", sorted(CASES))
def test_bad_config_is_refused_before_work(case, tmp_path, capsys):
    text, parts = CASES[case]
    cfg = _write(tmp_path, text)
    with pytest.raises(ConfigError) as info:
        cfg_obj, _ = load_config(cfg)
        make_plan(cfg_obj, cfg)
    _check_message(str(info.value), cfg, parts)
    _check_message(_run(cfg, tmp_path / "out", capsys), cfg, parts)
    assert not (tmp_path / "pwned").exists()  # no YAML tag ran anything


@pytest.mark.parametrize("case", sorted(XFAIL))
def test_bad_config_names_key_and_allowed_values(case, tmp_path, capsys, request):
    text, parts, fix = XFAIL[case]
    cfg = _write(tmp_path, text)
    with pytest.raises(ConfigError) as info:
        cfg_obj, _ = load_config(cfg)
        make_plan(cfg_obj, cfg)
    _check_message(str(info.value), cfg, parts)


def test_empty_grid_message_names_the_file_once(tmp_path):
    cfg = _write(tmp_path, CASES["empty_level_axis"][0])
    with pytest.raises(ConfigError) as info:
        make_plan(load_config(cfg)[0], cfg)
    assert str(info.value).count(str(cfg)) == 1, str(info.value)


def test_missing_config_file(tmp_path, capsys):
    cfg = tmp_path / "nothere.yaml"
    with pytest.raises(ConfigError, match="nothere.yaml: cannot read config: No such file or directory"):
        load_config(cfg)
    assert "cannot read config" in _run(cfg, tmp_path / "out", capsys)


# -- models and the output folder: refused before work, by `meshmark run` ------------------------------
MODEL_CASES = {
    "model_missing": ("models/nothere.ply", "nothere.ply: no such file"),
    "model_unknown_builtin": ("pymeshlab:cwo", "unknown built-in model 'pymeshlab:cwo'; known: pymeshlab:bunny"),
    "model_garbage": (str(DATA / "bad" / "garbage.ply"), "garbage.ply: not a PLY file"),
    "model_point_cloud": (str(DATA / "bad" / "point_cloud.ply"), "146 vertices but no faces"),
}
FIX_MODELS = ("bench/sweep/runner.py make_plan: check every model while validating (builtin name known, file "
              "loads: load_mesh_with_report) and raise ConfigError(f'{config_path}: models.{i}: {exc}'); "
              "today the error comes from cmd_run's model loading and names neither the config nor the key")


@pytest.mark.parametrize("case", sorted(MODEL_CASES))
def test_bad_model_is_refused_before_work(case, tmp_path, capsys):
    spec, part = MODEL_CASES[case]
    cfg = _write(tmp_path, _with(models=f"['{spec}']"))
    msg = _run(cfg, tmp_path / "out", capsys)
    assert part in msg


@pytest.mark.parametrize("case", sorted(MODEL_CASES))
def test_bad_model_message_names_config_and_key(case, tmp_path):
    spec, part = MODEL_CASES[case]
    cfg = _write(tmp_path, _with(models=f"['{spec}']"))
    with pytest.raises(ConfigError) as info:
        make_plan(load_config(cfg)[0], cfg)
    _check_message(str(info.value), cfg, ["models.0", part])


def test_output_folder_is_a_file(tmp_path, capsys):
    target = tmp_path / "results.txt"
    target.write_text("keep me\n")
    cfg = _write(tmp_path, _with(output=f"'{target}'"))
    rc = main(["run", str(cfg), "--quiet"])
    err = capsys.readouterr().err
    assert rc == 2 and err.strip() == f"meshmark: error: {cfg}: output: {target}: output folder is a file"
    assert target.read_text() == "keep me\n"


def test_output_folder_under_a_file(tmp_path, capsys):
    target = tmp_path / "results.txt"
    target.write_text("keep me\n")
    cfg = _write(tmp_path, _with(output=f"'{target / 'sub'}'"))
    assert main(["run", str(cfg), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert err == f"meshmark: error: {cfg}: output: {target / 'sub'}: cannot create output folder: Not a directory"
    assert target.read_text() == "keep me\n"


def test_output_folder_error_names_config_and_key(tmp_path, capsys):
    target = tmp_path / "results.txt"
    target.write_text("")
    cfg = _write(tmp_path, _with(output=f"'{target}'"))
    assert main(["run", str(cfg), "--quiet"]) == 2
    _check_message(capsys.readouterr().err.strip().removeprefix("meshmark: error: "), cfg, ["output"])


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into a read-only folder (the under-a-file case "
                    "above covers an output folder that cannot be written)")
def test_output_folder_not_writable(tmp_path, capsys):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    cfg = _write(tmp_path, _with(output=f"'{ro / 'out'}'"))
    assert main(["run", str(cfg), "--quiet"]) == 2
    assert "cannot create output folder: Permission denied" in capsys.readouterr().err


@pytest.mark.parametrize("case", ["unknown_attack", "python_object_apply", "empty_level_axis", "model_missing"])
@pytest.mark.slow
def test_bad_config_subprocess(case, tmp_path):
    """The real entry point: exit 2, one line, no traceback, no output, no side effect."""
    text = CASES[case][0] if case in CASES else _with(models="['models/nothere.ply']")
    cfg = _write(tmp_path, text)
    out = tmp_path / "out"
    proc = subprocess.run([str(MESHMARK), "run", str(cfg), "--out", str(out)], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr and proc.stderr.count("\n") == 1
    assert proc.stderr.startswith("meshmark: error: ") and proc.stdout == ""
    assert not out.exists() and not (tmp_path / "pwned").exists()


def test_every_error_is_a_meshmark_error():
    """ConfigError is what the CLI turns into exit 2."""
    assert issubclass(ConfigError, MeshmarkError)
