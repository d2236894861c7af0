"""`harness.prompts`, rendering version 3: a degenerate (zero-width or zero-height) box still covers one pixel
column and row, so it keeps a visible interior and a closed outline around it."""

from __future__ import annotations

import numpy as np
import pytest

from spvtp_bench.harness.prompts import OBJECT_COLOR, TARGET_COLOR, box_pixels, outline_width, render_boxes

H, W = 144, 256


@pytest.mark.parametrize(("box", "want"), [
    ((0.5, 0.25, 0.5, 0.75), (128, 36, 129, 108)),  # x1 == x2 on a pixel edge: column 128
    ((0.25, 0.5, 0.75, 0.5), (64, 72, 192, 73)),  # y1 == y2 on a pixel edge: row 72
    ((0.5, 0.5, 0.5, 0.5), (128, 72, 129, 73)),  # a point
    ((1.0, 1.0, 1.0, 1.0), (255, 143, 256, 144)),  # a point on the far corner: the last pixel
    ((0.0, 0.0, 0.0, 0.0), (0, 0, 1, 1)),
], ids=["zero-width", "zero-height", "point", "far-corner", "origin"])
def test_a_degenerate_box_covers_at_least_one_pixel(box: tuple, want: tuple) -> None:
    c1, r1, c2, r2 = box_pixels(box, H, W)
    assert (c1, r1, c2, r2) == want
    assert c2 - c1 >= 1 and r2 - r1 >= 1


@pytest.mark.parametrize("role", ["object", "target"])
def test_a_zero_width_and_zero_height_box_get_a_full_outline_around_one_pixel(role: str) -> None:
    """A point box at (128, 72): its pixel keeps the frame's value and the ring of ``lw`` pixels around it is
    drawn on all four sides (a (2 lw + 1)^2 square minus its centre)."""
    frame = np.full((H, W, 3), 7, np.uint8)
    box = (0.5, 0.5, 0.5, 0.5)
    img = render_boxes(frame, box, None) if role == "object" else render_boxes(frame, None, box)
    color = OBJECT_COLOR if role == "object" else TARGET_COLOR
    lw = outline_width(H, W)
    drawn = (img == np.array(color, np.uint8)).all(axis=-1)
    expect = np.zeros((H, W), bool)
    expect[72 - lw : 73 + lw, 128 - lw : 129 + lw] = True
    expect[72, 128] = False
    np.testing.assert_array_equal(drawn, expect)
    assert (img[72, 128] == 7).all()


def test_a_zero_height_box_keeps_its_row_inside_the_outline() -> None:
    frame = np.full((H, W, 3), 7, np.uint8)
    img = render_boxes(frame, (0.25, 0.5, 0.75, 0.5), None)  # row 72, columns 64..191
    lw = outline_width(H, W)
    red = (img == np.array(OBJECT_COLOR, np.uint8)).all(axis=-1)
    assert (img[72, 64:192] == 7).all()
    assert red[72 - lw : 72, 64 - lw : 192 + lw].all() and red[73 : 73 + lw, 64 - lw : 192 + lw].all()
    assert red.sum() == (2 * lw + 1) * (128 + 2 * lw) - 128
