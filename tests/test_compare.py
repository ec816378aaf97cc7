"""``meshmark compare``: hand-made results CSVs with known differences, and the exit codes."""
import csv

import pytest

from bench.cli import main
from bench.report.compare import compare_files, read_cells

COLUMNS = ["model", "n_vertices", "method", "method_label", "method_params", "key", "attack", "level",
           "trial", "rho", "ber", "status", "error", "t_embed_s", "t_attack_s", "t_extract_s"]


def cell(attack="none", level="{}", trial=0, key=11, rho=1.0, ber="", status="ok", error="", **kw):
    row = {"model": "pymeshlab:bunny", "n_vertices": 28088, "method": "average_normal",
           "method_label": "average_normal", "method_params": '{"alpha":0.05}', "key": key,
           "attack": attack, "level": level, "trial": trial, "rho": rho, "ber": ber,
           "status": status, "error": error, "t_embed_s": 0.25, "t_attack_s": 0.01, "t_extract_s": 0.02}
    row.update(kw)
    return row


BASE = [
    cell(),
    cell("noise_uniform", '{"amplitude":0.001}', rho=0.91),
    cell("noise_uniform", '{"amplitude":0.003}', rho=0.42),
    cell("simplify", '{"faces_removed":0.2}', rho=0.3, method="cho2007_mean", method_label="cho",
         method_params='{"n_bits":64}', ber=0.125),
]


def write(path, rows, columns=COLUMNS):
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=columns, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow(r)
    return str(path)


def run(capsys, *argv):
    code = main(["compare", *map(str, argv)])
    return code, capsys.readouterr()


@pytest.fixture
def base(tmp_path):
    return write(tmp_path / "base.csv", BASE)


def test_identical_files_exit_0(base, capsys):
    code, out = run(capsys, base, base)
    assert code == 0
    assert "4 match, 0 changed, 0 missing, 0 errored, 0 recovered, 0 new" in out.out
    assert "OK" in out.out


def test_timings_and_row_order_do_not_matter(base, tmp_path, capsys):
    rows = [dict(r, t_embed_s=9.0, t_attack_s=3.0, t_extract_s=1.0) for r in reversed(BASE)]
    code, out = run(capsys, base, write(tmp_path / "new.csv", rows))
    assert code == 0 and "4 match" in out.out


def test_rho_within_tolerance_matches_beyond_fails(base, tmp_path, capsys):
    rows = [dict(r) for r in BASE]
    rows[1]["rho"] = 0.91 + 0.015  # within 0.02
    code, _ = run(capsys, base, write(tmp_path / "a.csv", rows))
    assert code == 0
    rows[2]["rho"] = 0.42 - 0.05  # beyond 0.02
    code, out = run(capsys, base, write(tmp_path / "b.csv", rows))
    assert code == 1
    assert "3 match, 1 changed" in out.out
    changed = [line for line in out.out.splitlines() if line.startswith("changed")]
    assert len(changed) == 1
    assert '{"amplitude":0.003}' in changed[0] and "0.4200" in changed[0] and "0.3700" in changed[0]
    assert "-0.0500" in changed[0]
    assert "FAIL: 1 changed" in out.out
    # a looser tolerance accepts the same move
    code, _ = run(capsys, base, tmp_path / "b.csv", "--rho-tol", "0.06")
    assert code == 0


def test_ber_change_and_empty_ber(base, tmp_path, capsys):
    rows = [dict(r) for r in BASE]
    rows[3]["ber"] = 0.125 + 0.03
    code, out = run(capsys, base, write(tmp_path / "a.csv", rows))
    assert code == 1 and "ber moved by more than 0.02" in out.out
    code, _ = run(capsys, base, tmp_path / "a.csv", "--ber-tol", "0.05")
    assert code == 0
    rows = [dict(r) for r in BASE]
    rows[0]["ber"] = 0.0  # empty (zero-bit) in the baseline, a number now: a change
    code, out = run(capsys, base, write(tmp_path / "b.csv", rows))
    assert code == 1 and "1 changed" in out.out


def test_missing_cell_fails_new_cell_does_not(base, tmp_path, capsys):
    code, out = run(capsys, base, write(tmp_path / "a.csv", BASE[:3]))
    assert code == 1 and "1 missing" in out.out
    assert any(line.startswith("missing") and "simplify" in line for line in out.out.splitlines())
    extra = BASE + [cell("rotate", '{"axis":"random","degrees":5.0}', rho=0.99)]
    code, out = run(capsys, base, write(tmp_path / "b.csv", extra))
    assert code == 0 and "4 match" in out.out and "1 new" in out.out
    assert any(line.startswith("new") and "rotate" in line for line in out.out.splitlines())


def test_other_trial_or_key_is_another_cell(base, tmp_path, capsys):
    rows = [dict(r) for r in BASE]
    rows[1]["trial"] = 1
    code, out = run(capsys, base, write(tmp_path / "a.csv", rows))
    assert code == 1 and "1 missing" in out.out and "1 new" in out.out


def test_errored_cell_fails_recovered_does_not(base, tmp_path, capsys):
    rows = [dict(r) for r in BASE]
    rows[2].update(status="error", rho="", error="extract: MeshmarkError: boom")
    code, out = run(capsys, base, write(tmp_path / "a.csv", rows))
    assert code == 1 and "1 errored" in out.out and "boom" in out.out
    # the same file as baseline, the good one as new: the error recovered, nothing fails
    code, out = run(capsys, tmp_path / "a.csv", base)
    assert code == 0 and "1 recovered" in out.out


def test_identity_spelling_is_normalised(base, tmp_path, capsys):
    rows = [dict(r) for r in BASE]
    rows[1]["level"] = '{ "amplitude": 0.0010 }'
    rows[1]["key"] = "11.0"
    rows[3]["method_params"] = '{"n_bits": 64}'
    code, out = run(capsys, base, write(tmp_path / "a.csv", rows))
    assert code == 0, out.out


def test_null_hypothesis_rows_are_distinct_cells(tmp_path, capsys):
    cols = COLUMNS + ["hypothesis", "extract_key"]
    h1 = [dict(r, hypothesis="h1", extract_key=r["key"]) for r in BASE]
    h0 = [dict(BASE[0], hypothesis="h0_wrong_key", extract_key=99, rho=0.01),
          dict(BASE[0], hypothesis="h0_unwatermarked", extract_key=11, rho=0.0)]
    base = write(tmp_path / "base.csv", h1 + h0, cols)
    code, out = run(capsys, base, base)
    assert code == 0 and "6 match" in out.out
    moved = h1 + [dict(h0[0], rho=0.2), h0[1]]
    code, out = run(capsys, base, write(tmp_path / "a.csv", moved, cols))
    assert code == 1 and "1 changed" in out.out and "h0_wrong_key@99" in out.out
    # a file without the null columns holds h1 rows extracted with their own key
    code, out = run(capsys, write(tmp_path / "old.csv", BASE), write(tmp_path / "h1.csv", h1, cols))
    assert code == 0 and "4 match" in out.out


def test_unreadable_inputs_exit_2(base, tmp_path, capsys):
    code, out = run(capsys, base, tmp_path / "absent.csv")
    assert code == 2 and "cannot read" in out.err
    (tmp_path / "junk.csv").write_bytes(b"\x89PNG\r\n\x1a\n\x00\xff\xfe garbage")
    code, out = run(capsys, tmp_path / "junk.csv", base)
    assert code == 2 and "meshmark: error:" in out.err
    (tmp_path / "other.csv").write_text("a,b,c\n1,2,3\n")
    code, out = run(capsys, base, tmp_path / "other.csv")
    assert code == 2 and "missing columns" in out.err
    code, out = run(capsys, base, write(tmp_path / "dup.csv", BASE + BASE[:1]))
    assert code == 2 and "repeats the cell" in out.err
    code, out = run(capsys, base, tmp_path)  # a folder
    assert code == 2


def test_api_report(base, tmp_path):
    rows = [dict(r) for r in BASE]
    rows[0]["rho"] = 0.5
    rep = compare_files(base, write(tmp_path / "a.csv", rows))
    assert not rep.ok and rep.counts["changed"] == 1 and rep.n_match == 3
    assert len(read_cells(base)) == 4


def test_added_method_parameter_pairs_cells(base, tmp_path, capsys):
    # the method gained a parameter "spread" (default 1): every method_params text changes
    rows = [dict(r) for r in BASE]
    for r in rows[:3]:
        r["method_params"] = '{"alpha":0.05,"spread":1}'
    code, out = run(capsys, base, write(tmp_path / "a.csv", rows))
    assert code == 0, out.out
    assert "4 match, 0 changed, 0 missing" in out.out and "0 new" in out.out
    assert "added since the baseline (spread): 3 of them match" in out.out
    # paired cells are still compared
    rows[1]["rho"] = 0.5
    code, out = run(capsys, base, write(tmp_path / "b.csv", rows))
    assert code == 1 and "1 changed" in out.out and "parameters added since the baseline: spread" in out.out
    # a changed value is another setting: missing + new
    rows = [dict(r) for r in BASE]
    rows[0]["method_params"] = '{"alpha":0.06}'
    code, out = run(capsys, base, write(tmp_path / "c.csv", rows))
    assert code == 1 and "1 missing" in out.out and "1 new" in out.out
