"""Issue 35 (minor items): figures wrap their panels into rows, and each setting's own threshold is drawn.

A ROC figure of 8 settings was one row of 8 panels, 4032 x 468 px; the robustness plots drew the
first setting's threshold (0.15) for a panel that also held a setting thresholded at 0.5.
"""
from __future__ import annotations

import matplotlib.image

from bench.report.plots import MAX_COLUMNS, panel_grid, save_figure, threshold_lines


def test_eight_panels_wrap_into_two_rows_of_four(tmp_path):
    fig, axes = panel_grid(8, 4.2, 3.9)
    assert len(axes) == 8 and all(ax.get_visible() for ax in axes)
    (png,) = save_figure(fig, tmp_path, "roc", ("png",))
    height, width = matplotlib.image.imread(png).shape[:2]
    assert (width, height) == (round(4.2 * MAX_COLUMNS * 120), round(3.9 * 2 * 120))  # 2016 x 936 at 120 dpi


def test_the_unused_cells_of_the_last_row_are_hidden():
    fig, axes = panel_grid(5, 4.0, 3.0)
    assert len(axes) == 5 and len(fig.axes) == 8
    assert sum(ax.get_visible() for ax in fig.axes) == 5
    fig2, axes2 = panel_grid(2, 4.0, 3.0)
    assert len(fig2.axes) == 2 and tuple(fig2.get_size_inches()) == (8.0, 3.0)


def _dashed(ax) -> list[tuple[float, str]]:
    return sorted((line.get_ydata()[0], line.get_label()) for line in ax.lines if line.get_linestyle() == "--")


def test_each_setting_draws_its_own_threshold():
    fig, (ax,) = panel_grid(1, 4.0, 3.0)
    threshold_lines(ax, {"outside-zero-bit": 0.15, "paper-5%": 0.5}, {"outside-zero-bit": "C0", "paper-5%": "C1"})
    assert _dashed(ax) == [(0.15, "outside-zero-bit: threshold 0.15"), (0.5, "paper-5%: threshold 0.5")]


def test_one_shared_threshold_is_one_grey_line():
    fig, (ax,) = panel_grid(1, 4.0, 3.0)
    threshold_lines(ax, {"a": 0.5, "b": 0.5}, {"a": "C0", "b": "C1"})
    assert _dashed(ax) == [(0.5, "threshold 0.5")]
