"""Tests of hierface_core.evaluation.plots: what the figures show, measured in their pixels."""

from __future__ import annotations

import os

import cv2
import numpy as np
import pytest

from hierface_core.errors import HierfaceError
from hierface_core.evaluation import plots as P
from hierface_core.evaluation.plots import (
    PALETTE,
    Series,
    bar_plot,
    encode_png,
    image_grid,
    line_plot,
    scatter_plot,
    stack,
    write_png,
)

RED = (0, 0, 220)
NAN = float("nan")


def near(img: np.ndarray, color, tol: int = 40) -> np.ndarray:
    """(H, W) bool: pixels within ``tol`` of ``color`` in every channel."""
    return np.all(np.abs(img.astype(int) - np.array(color)) <= tol, axis=2)


def frame(img: np.ndarray) -> tuple[int, int, int, int]:
    """(top, bottom, left, right) rows / columns of the plot frame: the long dark lines."""
    dark = np.all(img < 120, axis=2)
    rows = np.flatnonzero(dark.sum(1) > 0.5 * img.shape[1])
    cols = np.flatnonzero(dark.sum(0) > 0.5 * img.shape[0])
    assert len(rows) >= 2 and len(cols) >= 2, "no plot frame found"
    return rows[0], rows[-1], cols[0], cols[-1]


def column_of(img: np.ndarray, i: float, n: int) -> float:
    """Image column of x = i in a line plot of x = 0 .. n - 1 (drawn edge to edge)."""
    _, _, left, right = frame(img)
    return left + 1 + i * (right - left - 2) / (n - 1)


# ------------------------------------------------------------------ shapes

@pytest.mark.parametrize("make, size", [
    (lambda s: line_plot([Series("a", np.arange(5.0))], size=s), (640, 240)),
    (lambda s: scatter_plot([Series("a", [1.0, 2, 3], x=[3.0, 1, 2])], size=s), (300, 330)),
    (lambda s: bar_plot(["f0", "f1"], {"m": [0.1, 0.2]}, size=s), (500, 200)),
])
def test_output_shape_and_dtype(make, size):
    img = make(size)
    assert img.shape == (size[1], size[0], 3)
    assert img.dtype == np.uint8


def test_default_sizes():
    assert line_plot([Series("a", [1.0, 2.0])]).shape == (320, 960, 3)
    assert scatter_plot([Series("a", [1.0, 2.0], x=[0.0, 1.0])]).shape == (480, 480, 3)
    assert bar_plot(["a"], {"m": [1.0]}).shape == (320, 960, 3)


def test_same_input_same_pixels():
    s = [Series("a", np.sin(np.arange(200) / 7)), Series("b", np.cos(np.arange(200) / 7), style="dashed")]
    assert np.array_equal(line_plot(s, title="t"), line_plot(s, title="t"))


# ------------------------------------------------------------------ line plot

def test_horizontal_line_lands_on_the_middle_row():
    img = line_plot([Series("half", np.full(50, 0.5), color=RED)], ylim=(0, 1), legend=False)
    top, bottom, left, right = frame(img)
    rows, cols = np.nonzero(near(img, RED, 10))
    assert len(rows) > 0.8 * (right - left)          # spans the plot width
    assert abs(rows.mean() - (top + bottom) / 2) <= 1.5
    assert rows.min() > top + (bottom - top) // 4     # nothing near the top
    # and y = 1 with the same limits is at the top
    img1 = line_plot([Series("one", np.full(50, 1.0), color=RED)], ylim=(0, 1), legend=False)
    assert np.nonzero(near(img1, RED, 10))[0].mean() < top + 3


def test_nan_is_a_gap():
    n = 100
    y = np.sin(np.arange(n) / 6.0)
    y[40:60] = NAN
    img = line_plot([Series("s", y, color=RED)], legend=False)
    red = near(img, RED)
    a, b = column_of(img, 39, n), column_of(img, 60, n)
    assert not red[:, int(a) + 4:int(b) - 3].any()
    assert red[:, int(column_of(img, 20, n))].any()
    assert red[:, int(column_of(img, 80, n))].any()


def test_dashed_has_fewer_coloured_pixels_than_solid():
    y = np.sin(np.arange(150) / 9.0)
    solid = near(line_plot([Series("s", y, color=RED)], legend=False), RED, 60).sum()
    dashed = near(line_plot([Series("s", y, color=RED, style="dashed")], legend=False), RED, 60).sum()
    assert 0.3 * solid < dashed < 0.8 * solid


def test_dashes_run_along_the_line_not_per_segment():
    # 800 points: every segment is about 1 px, shorter than a dash. Restarting the pattern
    # at each vertex would draw a solid line.
    y = np.linspace(0.0, 1.0, 800)
    solid = near(line_plot([Series("s", y, color=RED)], legend=False), RED, 60).sum()
    dashed = near(line_plot([Series("s", y, color=RED, style="dashed")], legend=False), RED, 60).sum()
    assert dashed < 0.8 * solid


def test_points_style_draws_separate_markers():
    img = line_plot([Series("p", [0.0, 1.0, 0.0, 1.0, 0.0], color=RED, style="points")], legend=False)
    n_blobs, _ = cv2.connectedComponents(near(img, RED, 60).astype(np.uint8))
    assert n_blobs - 1 == 5


def test_awkward_series_are_drawn():
    # empty, all-NaN, constant, single point, lone points between gaps: no error, still the frame
    for series in ([], [Series("nan", [NAN, NAN])], [Series("one", [3.0], x=[7.0])]):
        img = line_plot(series)
        assert img.shape == (320, 960, 3)
        frame(img)
    const = line_plot([Series("c", np.full(40, 2.5), color=RED)], legend=False)
    rows = np.nonzero(near(const, RED, 10))[0]
    top, bottom, _, _ = frame(const)
    assert len(rows) and top + 5 < rows.mean() < bottom - 5        # padded range: not on the frame
    single = line_plot([Series("one", [3.0], color=RED)], legend=False)
    assert near(single, RED, 10).sum() >= 5
    lone = line_plot([Series("l", [1.0, NAN, 2.0, NAN, 1.5], color=RED)], legend=False)
    assert cv2.connectedComponents(near(lone, RED, 60).astype(np.uint8))[0] - 1 == 3


def test_ylim_clips_at_the_frame():
    img = line_plot([Series("c", np.linspace(-100, 100, 50), color=RED)], ylim=(-1, 1), legend=False)
    top, bottom, _, _ = frame(img)
    rows = np.nonzero(near(img, RED, 60))[0]
    assert rows.min() >= top and rows.max() <= bottom


def test_ten_thousand_points_with_gaps_draw_every_style():
    """The long series of a report (its speed: bench/bench_plots.py)."""
    rng = np.random.default_rng(0)
    y = np.cumsum(rng.normal(size=10_000))
    y[::50] = NAN
    img = line_plot([Series("a", y), Series("b", y + 5, style="dashed"), Series("c", y - 5, style="points")])
    assert img.shape == (320, 960, 3)
    for colour in PALETTE[:3]:
        assert near(img, colour, 10).sum() > 100


def test_colours_come_from_the_palette_in_order():
    img = line_plot([Series("a", [0.0, 1.0]), Series("b", [1.0, 0.0], color=RED), Series("c", [0.5, 0.5])],
                    legend=False)
    assert near(img, PALETTE[0], 10).sum() > 50
    assert near(img, PALETTE[1], 10).sum() > 50     # c: the second colour, b had its own
    assert near(img, PALETTE[2], 10).sum() == 0


def test_tick_labels_have_no_float_noise():
    _, labels = P._choose_ticks(0.0, 0.9, 300, 30)
    assert "0.3" in labels and all(len(t) <= 4 for t in labels)
    _, labels = P._choose_ticks(-0.31, 0.31, 300, 40)
    assert "0.0" in labels and "-0.0" not in labels


# ------------------------------------------------------------------ bar plot

def tallest_run(mask: np.ndarray) -> int:
    """Longest vertical run of True in any column of a (H, W) mask."""
    m = np.vstack([np.zeros((1, mask.shape[1]), bool), mask, np.zeros((1, mask.shape[1]), bool)]).astype(np.int8)
    best = 0
    for col in m.T:
        edges = np.flatnonzero(np.diff(col))
        if len(edges):
            best = max(best, int((edges[1::2] - edges[::2]).max()))
    return best


def bar_heights(img: np.ndarray, colors) -> list[int]:
    """Height of the tallest bar of each colour (a legend swatch is a separate, shorter run)."""
    return [tallest_run(near(img, c, 10)) for c in colors]


def test_bar_heights_follow_the_values():
    img = bar_plot(["fold 0"], {"A": [0.2], "B": [0.6], "C": [0.4]}, ylim=(0, 1))
    h_a, h_b, h_c = bar_heights(img, PALETTE[:3])
    assert h_a < h_c < h_b
    assert h_b / h_a == pytest.approx(3.0, rel=0.05)
    assert h_c / h_a == pytest.approx(2.0, rel=0.05)


def test_nan_bar_draws_no_bar():
    img = bar_plot(["a", "b"], {"A": [0.5, NAN]})
    _, _, left, right = frame(img)
    tall = np.flatnonzero(near(img, PALETTE[0], 10).sum(0) > 20)
    assert len(tall) > 10
    assert tall.max() < (left + right) / 2           # only the first category has a bar


def test_negative_bar_goes_below_the_zero_line():
    img = bar_plot(["up", "down"], {"A": [0.5, -0.5]}, target=0.3)
    mask = near(img, PALETTE[0], 10)
    _, _, left, right = frame(img)
    mid = int((left + right) / 2)
    up_rows = np.nonzero(mask[:, :mid])[0]
    down_rows = np.nonzero(mask[:, mid:])[0]
    assert np.median(up_rows) < np.median(down_rows)
    # same length up and down (less the zero line's row; the target line crosses only the dashes' gaps)
    assert abs(tallest_run(mask[:, :mid]) - tallest_run(mask[:, mid:])) <= 2


def test_target_line_is_drawn():
    plain = bar_plot(["a"], {"A": [0.2]}, ylim=(0, 1))
    with_target = bar_plot(["a"], {"A": [0.2]}, ylim=(0, 1), target=0.65)
    top, bottom, left, right = frame(plain)
    dark = np.all(with_target < 90, axis=2) & ~np.all(plain < 90, axis=2)
    rows = np.nonzero(dark[:, left + 1:right])[0]
    expected = bottom - 1 - 0.65 * (bottom - top - 2)
    assert abs(np.median(rows) - expected) <= 2


# ------------------------------------------------------------------ scatter plot

def test_ellipse_of_a_wider_group_is_larger():
    rng = np.random.default_rng(3)
    a = rng.normal(0, 0.5, (300, 2)) + [-3, 0]
    b = rng.normal(0, 2.0, (300, 2)) + [3, 0]
    order = rng.permutation(300)                      # x not sorted
    groups = [Series("narrow", a[order, 1], x=a[order, 0]), Series("wide", b[:, 1], x=b[:, 0])]
    with_e = scatter_plot(groups)
    without = scatter_plot(groups, ellipses=False)
    changed = np.any(with_e != without, axis=2)
    areas = []
    for c in PALETTE[:2]:
        ys, xs = np.nonzero(near(with_e, c, 12) & changed)
        assert len(ys) > 50
        areas.append((xs.max() - xs.min()) * (ys.max() - ys.min()))
    assert areas[1] > 3 * areas[0]


def test_scatter_without_ellipses_has_no_opaque_outline():
    rng = np.random.default_rng(4)
    g = [Series("g", rng.normal(size=200), x=rng.normal(size=200))]
    img = scatter_plot(g, ellipses=False)
    assert near(img, PALETTE[0], 4).sum() == 0       # points are semi-transparent
    assert near(scatter_plot(g), PALETTE[0], 4).sum() > 100


# ------------------------------------------------------------------ images

def test_image_grid_size_and_empty_cells():
    rng = np.random.default_rng(5)
    w, h = 30, 40
    imgs = [[rng.integers(0, 256, (h, w, 3), dtype=np.uint8) for _ in range(3)] for _ in range(2)]
    cells = [[imgs[0][0], None, imgs[0][2]], [imgs[1][0], imgs[1][1], None]]
    out = image_grid(cells)
    m, g = P.GRID_MARGIN, P.GRID_GAP
    assert out.shape == (2 * m + 2 * h + g, 2 * m + 3 * w + 2 * g, 3)
    for r in range(2):
        for c in range(3):
            y, x = m + r * (h + g), m + c * (w + g)
            cell = out[y:y + h, x:x + w]
            if cells[r][c] is None:
                assert np.all(cell == P.EMPTY_CELL_COLOR)
            else:
                assert np.array_equal(cell, cells[r][c])


def test_image_grid_resizes_labels_and_grey_input():
    grey = np.full((20, 20), 90, np.uint8)
    out = image_grid([[grey, None], [None, grey]], row_labels=["truth", "hierface"], col_labels=["f1", "f2"],
                     cell_size=(64, 64), title="crops")
    m, g = P.GRID_MARGIN, P.GRID_GAP
    assert out.shape[0] > 2 * m + 2 * 64 + g and out.shape[1] > 2 * m + 2 * 64 + g
    for color in ((90, 90, 90), P.EMPTY_CELL_COLOR):   # the two images, scaled up; the two empty cells
        _, _, stats, _ = cv2.connectedComponentsWithStats(near(out, color, 0).astype(np.uint8))
        big = stats[1:][stats[1:, cv2.CC_STAT_AREA] > 100]   # not the odd anti-aliased text pixel
        assert len(big) == 2
        assert np.all(big[:, cv2.CC_STAT_AREA] == 64 * 64)
        assert np.all(big[:, cv2.CC_STAT_WIDTH] == 64) and np.all(big[:, cv2.CC_STAT_HEIGHT] == 64)


def test_stack_pads_smaller_panels():
    a = np.zeros((10, 20, 3), np.uint8)
    b = np.zeros((30, 5), np.uint8)
    assert stack([a, b], columns=2, gap=4).shape == (30, 29, 3)
    out = stack([a, b], gap=4)
    assert out.shape == (44, 20, 3)
    assert np.all(out[10:14] == 255) and np.all(out[14:, :7] == 255)


# ------------------------------------------------------------------ files

@pytest.mark.parametrize("shape", [(37, 53, 3), (37, 53)])
def test_encode_png_round_trips(shape):
    img = np.random.default_rng(6).integers(0, 256, shape, dtype=np.uint8)
    back = cv2.imdecode(np.frombuffer(encode_png(img), np.uint8), cv2.IMREAD_UNCHANGED)
    assert np.array_equal(back, img)


def test_write_png_replaces_and_leaves_no_temporary(tmp_path):
    target = tmp_path / "fig.png"
    target.write_bytes(b"old")
    img = line_plot([Series("a", [0.0, 1.0])])
    write_png(target, img)
    assert os.listdir(tmp_path) == ["fig.png"]
    assert np.array_equal(cv2.imread(str(target)), img)


def test_write_png_failure_leaves_old_file_and_no_temporary(tmp_path, monkeypatch):
    target = tmp_path / "fig.png"
    target.write_bytes(b"old")

    def fail(*args, **kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "replace", fail)
    with pytest.raises(HierfaceError):
        write_png(target, np.zeros((4, 4, 3), np.uint8))
    monkeypatch.undo()
    assert os.listdir(tmp_path) == ["fig.png"]
    assert target.read_bytes() == b"old"


def test_write_png_of_a_bad_image_writes_nothing(tmp_path):
    with pytest.raises(ValueError, match="uint8"):
        write_png(tmp_path / "f.png", np.zeros((4, 4, 3)))
    assert os.listdir(tmp_path) == []


# ------------------------------------------------------------------ bad input

def test_bad_inputs_raise_clear_errors():
    with pytest.raises(ValueError, match="x has 2 values but y has 3"):
        Series("a", [1.0, 2.0, 3.0], x=[0.0, 1.0])
    with pytest.raises(ValueError, match="unknown style 'dotted'"):
        Series("a", [1.0], style="dotted")
    with pytest.raises(ValueError, match="one-dimensional"):
        Series("a", np.zeros((3, 2)))
    with pytest.raises(ValueError, match="color"):
        Series("a", [1.0], color=(0, 0, 300))
    with pytest.raises(ValueError, match="width"):
        Series("a", [1.0], width=0)
    float_img = np.zeros((8, 8, 3), np.float64)
    with pytest.raises(ValueError, match="uint8"):
        image_grid([[float_img]])
    with pytest.raises(ValueError, match="uint8"):
        encode_png(float_img)
    with pytest.raises(ValueError, match="uint8"):
        stack([float_img])
    with pytest.raises(ValueError, match=r"\(H, W, 3\)"):
        encode_png(np.zeros((4, 4, 2), np.uint8))
    with pytest.raises(ValueError, match="has 1 values but there are 2 categories"):
        bar_plot(["a", "b"], {"m": [1.0]})
    with pytest.raises(ValueError, match="ylim"):
        line_plot([Series("a", [1.0])], ylim=(1, 0))
    with pytest.raises(ValueError, match="needs x and y"):
        scatter_plot([Series("a", [1.0, 2.0])])
    with pytest.raises(ValueError, match="no room"):
        line_plot([Series("a", [1.0])], size=(40, 30))
    with pytest.raises(ValueError, match="at least one cell"):
        image_grid([])
