"""The sweep runner with and without null-hypothesis runs (bench.sweep.runner, bench.sweep.config)."""
import textwrap

import pytest

from bench.sweep.config import derive_wrong_keys, load_config
from bench.sweep.results import rows_to_csv
from bench.sweep.results import COLUMNS, TIMING_COLUMNS
from bench.sweep.runner import make_plan
from bench.sweep.driver import execute
from watermark.errors import ConfigError

TINY = """
name: tiny
seed: 5
trials: 2
models: [pymeshlab:cow]
methods:
  - name: average_normal
    params: {alpha: 0.05, capacity: 0.05}
  - name: cho2007_mean
keys: 1
attacks:
  - name: none
  - name: noise_uniform
    levels: {amplitude: 0.002}
metrics: []
attack_metrics: []
"""
NULL = "null_runs: {unwatermarked: true, wrong_keys: 2}\n"


def _write(tmp_path, text, name="c.yaml"):
    p = tmp_path / name
    p.write_text(textwrap.dedent(text))
    return p


def _run(path, jobs=1):
    cfg, _ = load_config(path)
    plan = make_plan(cfg, path)
    return plan, execute(plan, cfg, jobs, progress=False)


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("runner")
    plain = _run(_write(tmp, TINY, "plain.yaml"))
    null = _run(_write(tmp, TINY + NULL, "null.yaml"))
    return plain, null


def _strip(row):
    return {c: row.get(c) for c in COLUMNS if c not in TIMING_COLUMNS}


def test_rows_per_hypothesis(runs):
    (plan0, rows0), (plan, rows) = runs
    n_cells = plan.n_cells
    assert n_cells == 2 * (1 + 2)  # 2 methods x (none + 2 noise trials)
    assert len(rows0) == n_cells == plan0.n_rows
    assert len(rows) == plan.n_rows == 4 * n_cells
    count = {h: sum(r["hypothesis"] == h for r in rows) for h in ("h1", "h0_unwatermarked", "h0_wrong_key")}
    assert count == {"h1": n_cells, "h0_unwatermarked": n_cells, "h0_wrong_key": 2 * n_cells}
    assert all(r["status"] == "ok" for r in rows), [r["error"] for r in rows if r["status"] != "ok"]
    assert {r["hypothesis"] for r in rows0} == {"h1"}


def test_h1_rows_identical_to_a_run_without_null_runs(runs):
    (_, rows0), (_, rows) = runs
    h1 = [r for r in rows if r["hypothesis"] == "h1"]
    assert [_strip(r) for r in h1] == [_strip(r) for r in rows0]


def test_null_rows_follow_their_cell_in_plan_order(runs):
    _, (plan, rows) = runs
    g = plan.groups[0]
    assert len(g.wrong_keys) == 2 and g.key not in g.wrong_keys and len(set(g.wrong_keys)) == 2
    for i in range(0, len(rows), 4):
        block = rows[i:i + 4]
        assert [r["hypothesis"] for r in block] == ["h1", "h0_unwatermarked", "h0_wrong_key", "h0_wrong_key"]
        assert len({(r["attack"], r["level"], r["trial"], r["attack_seed"], r["method"]) for r in block}) == 1
        assert [r["extract_key"] for r in block] == [block[0]["key"]] * 2 + list(g.wrong_keys)
        # the wrong-key rows read the cell's attacked mesh: no attack time of their own, same size
        assert block[2].get("t_attack_s") is None and block[1]["t_attack_s"] is not None
        assert block[2]["n_vertices_attacked"] == block[0]["n_vertices_attacked"]


def test_null_rho_is_small_and_right_key_detects(runs):
    _, (_, rows) = runs
    for r in rows:
        if r["hypothesis"] == "h1" and r["attack"] == "none":
            assert r["detected"] and r["rho"] > 0.9
        if r["hypothesis"] != "h1":
            assert not r["detected"] and abs(r["rho"]) < 0.5


def test_p_value_filled_for_every_method(runs):
    _, (_, rows) = runs
    assert {r["method"] for r in rows} == {"average_normal", "cho2007_mean"}
    assert all(r["p_value"] is not None and 0 <= r["p_value"] <= 1 for r in rows)
    from scipy.stats import binom

    for r in rows:
        if r["method"] == "cho2007_mean":  # exact binomial tail of the matching bits
            matches = round(64 * (1 - r["ber"]))
            assert r["p_value"] == pytest.approx(binom.sf(matches - 1, 64, 0.5))


def test_empty_metric_lists_work(runs):
    _, (_, rows) = runs
    for c in ("embed_mrms", "embed_hausdorff", "embed_msdm2", "attack_mrms"):
        assert all(r.get(c) is None for r in rows)


def test_parallel_run_gives_the_same_csv(tmp_path, runs):
    _, (_, rows) = runs
    _, rows2 = _run(_write(tmp_path, TINY + NULL), jobs=2)
    cols = [c for c in COLUMNS if c not in TIMING_COLUMNS]
    assert rows_to_csv(rows2, cols) == rows_to_csv(rows, cols)


def test_wrong_keys_are_deterministic(tmp_path):
    cfg, _ = load_config(_write(tmp_path, TINY + "null_runs: {wrong_keys: 5}\n"))
    a, b = derive_wrong_keys(cfg, 123), derive_wrong_keys(cfg, 123)
    assert a == b and len(set(a)) == 5 and 123 not in a
    assert derive_wrong_keys(cfg, 124) != a
    cfg0, _ = load_config(_write(tmp_path, TINY))
    assert derive_wrong_keys(cfg0, 123) == () and not cfg0.null_runs.enabled


def test_null_runs_in_error_rows_when_embedding_fails(tmp_path):
    # capacity as a count larger than the cow: the embedding fails, every row is an error row
    text = TINY.replace("{alpha: 0.05, capacity: 0.05}", "{alpha: 0.05, capacity: 100000}")
    text = text.replace("  - name: cho2007_mean\n", "")
    plan, rows = _run(_write(tmp_path, text + NULL))
    assert len(rows) == plan.n_rows == 4 * plan.n_cells
    assert all(r["status"] == "error" and r["error"].startswith("embed:") for r in rows)
    assert [r["hypothesis"] for r in rows[:4]] == ["h1", "h0_unwatermarked", "h0_wrong_key", "h0_wrong_key"]


def test_bare_null_key_is_explained(tmp_path):
    with pytest.raises(ConfigError, match="null_runs"):
        load_config(_write(tmp_path, TINY + "null: {unwatermarked: true}\n"))
    with pytest.raises(ConfigError, match="null_runs.wrong"):
        load_config(_write(tmp_path, TINY + "null_runs: {wrong: 2}\n"))
    with pytest.raises(ConfigError, match="wrong_keys"):
        load_config(_write(tmp_path, TINY + "null_runs: {wrong_keys: -1}\n"))
