"""``meshmark paper --quick``: the figure command on the embedded bunny writes every expected file."""
import csv

import numpy as np
import pytest

from bench.cli import main
from bench.paper import ablation_settings, short_name

EXPECTED = ["results.csv", "manifest.json", "table1.csv", "table1.md", "robustness_vs_paper.csv",
            "robustness_vs_paper.md", "fig2_bunny-quick.png", "fig3_noise.png", "fig4_taubin.png",
            "fig5_simplification.png", "figures.csv", "baseline.md", "robustness.md"]


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("paper")
    assert main(["paper", "--quick", "--quiet", "--out", str(out)]) == 0
    return out


@pytest.mark.slow
def test_quick_run_writes_the_expected_files(quick_run):
    for name in EXPECTED:
        p = quick_run / name
        assert p.is_file() and p.stat().st_size > 0, name


def test_figures_are_images_of_the_panels(quick_run):
    from PIL import Image

    for name in ("fig2_bunny-quick.png", "fig3_noise.png", "fig4_taubin.png", "fig5_simplification.png"):
        img = np.asarray(Image.open(quick_run / name).convert("RGB"))
        assert img.shape[0] > 200 and img.shape[1] > 400
        assert (img < 250).any(axis=2).mean() > 0.05  # there is something drawn


def test_table1_sets_the_paper_beside_ours(quick_run):
    text = (quick_run / "table1.md").read_text()
    for paper in ("ρ > 0.95", "ρ > 0.89", "ρ < 0.43", "ρ < 0.53", "ρ < 0.55"):
        assert paper in text
    rows = list(csv.DictReader(open(quick_run / "table1.csv")))
    assert len(rows) == 8  # translation, rotation 1/2/5, scale 0.9/0.99/1.001/1.009
    ours = [c for c in rows[0] if c.startswith("bunny-quick /")]
    assert len(ours) == 3
    for r in rows:  # the frame is exact: every similarity keeps rho = 1
        assert all(r[c].startswith("1.00") for c in ours)


def test_figure_numbers_are_listed(quick_run):
    rows = list(csv.DictReader(open(quick_run / "figures.csv")))
    figs = {r["figure"] for r in rows}
    assert figs == {"fig2", "fig3_noise", "fig4_taubin", "fig5_simplification"}
    fig2 = [r for r in rows if r["figure"] == "fig2"]
    assert [r["setting"] for r in fig2] == ["paper-5%", "paper-20%", "paper-50%"]
    assert all(float(r["rho"]) == 1.0 for r in fig2)
    mrms = [float(r["mrms"]) for r in fig2]
    assert mrms == sorted(mrms)  # more watermarked vertices, more distortion
    for r in rows:
        assert 0 <= float(r["msdm2"]) <= 1 and float(r["mrms"]) >= 0


def test_ablation_settings_toggle_one_lever_at_a_time():
    faithful = {"alpha": 0.05, "capacity": 0.05}
    beat = {"alpha": 0.01, "capacity": 0.05, "shape": "bump", "bump_rings": 2, "spread": 8}
    out = dict(ablation_settings(faithful, beat))
    assert out["faithful"] == faithful and out["beat"] == beat
    assert out["faithful + spread"] == dict(faithful, spread=8)
    assert out["faithful + shape"] == dict(faithful, shape="bump", bump_rings=2, alpha=0.01)
    assert out["beat − spread"] == {"alpha": 0.01, "capacity": 0.05, "shape": "bump", "bump_rings": 2}
    assert out["beat − shape"] == {"alpha": 0.05, "capacity": 0.05, "spread": 8}
    assert out["beat + resample auto_ray"] == dict(beat, resample="auto_ray")
    assert out["faithful + region_share 0.05"] == dict(faithful, region_share=0.05)


def test_short_names():
    assert short_name("../../shared/models/stanford_bunny_bun_zipper_original.ply") == "bunny"
    assert short_name("cow_classic_viewpoint_2904v_5804f_mepp2.off") == "cow"
    assert short_name("spot_kcrane_triangulated_2930v_5856f.obj") == "spot"
