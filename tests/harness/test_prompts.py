"""Prompt variants and interventions do what they claim."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from spvtp_bench.errors import ConfigError
from spvtp_bench.harness.prompts import (
    CONDITIONS,
    OBJECT_COLOR,
    OUTLINE_INPUT_PX,
    RENDERING,
    TARGET_COLOR,
    VARIANTS,
    PromptConditioner,
    Prompts,
    box_pixels,
    check_condition,
    coordinate_prompts,
    derangement,
    outline_width,
    render_boxes,
    rendered_roles,
)

PID = "a" * 64


def boxes(n: int = 6) -> dict[str, tuple]:
    rng = np.random.default_rng(0)
    out = {}
    for i in range(n):
        c = rng.uniform(0.3, 0.7, 4)
        out[f"s/t{i}/e"] = ((c[0] - 0.05, c[1] - 0.05, c[0] + 0.05, c[1] + 0.05), (c[2] - 0.08, c[3] - 0.04, c[2] + 0.08, c[3] + 0.04))
    return out


def test_swap_exchanges_roles() -> None:
    b = boxes()
    pc = PromptConditioner(b, PID, 0)
    for k, (o, t) in b.items():
        p = pc.prompts("swap", k + "@4", k)
        assert p.object_box == t and p.target_box == o


@pytest.mark.parametrize("role", ["object", "target"])
def test_shuffle_is_a_derangement_and_deterministic(role: str) -> None:
    b = boxes(7)
    pc = PromptConditioner(b, PID, 0)
    j = 0 if role == "object" else 1
    src = pc.shuffle_source(f"shuffle-{role}")
    assert sorted(src.values()) == sorted(b)  # a permutation of the episodes
    for k in b:
        p = pc.prompts(f"shuffle-{role}", k + "@4", k)
        got = (p.object_box, p.target_box)
        assert got[j] != b[k][j] and got[j] == b[src[k]][j]  # never its own prompt
        assert got[1 - j] == b[k][1 - j]  # the other role is untouched
    assert PromptConditioner(b, PID, 0).shuffle_source(f"shuffle-{role}") == src
    assert any(PromptConditioner(b, PID, s).shuffle_source(f"shuffle-{role}") != src for s in range(1, 5))


def test_derangement_has_no_fixed_point() -> None:
    rng = np.random.default_rng(0)
    for n in (2, 3, 10):
        for _ in range(20):
            assert not np.any(derangement(n, rng) == np.arange(n))
    with pytest.raises(ConfigError):
        derangement(1, rng)


@pytest.mark.parametrize("f", [0.02, 0.05, 0.10, 0.20])
def test_jitter_moves_centres_by_exactly_f(f: float) -> None:
    b = {"s/t/e": ((0.4, 0.4, 0.5, 0.5), (0.45, 0.3, 0.55, 0.42))}
    pc = PromptConditioner(b, PID, 3)
    dists = []
    for t in range(20):
        p = pc.prompts(f"jitter-{f:.2f}", f"s/t/e@{t}", "s/t/e")
        for new, old in ((p.object_box, b["s/t/e"][0]), (p.target_box, b["s/t/e"][1])):
            n, o = np.array(new), np.array(old)
            np.testing.assert_allclose(n[2:] - n[:2], o[2:] - o[:2], atol=1e-12)  # size kept (no clipping here)
            dists.append(np.linalg.norm((n[:2] + n[2:]) / 2 - (o[:2] + o[2:]) / 2))
    np.testing.assert_allclose(dists, f, atol=1e-12)
    p1 = pc.prompts(f"jitter-{f:.2f}", "s/t/e@1", "s/t/e")
    p2 = PromptConditioner(b, PID, 3).prompts(f"jitter-{f:.2f}", "s/t/e@1", "s/t/e")  # no call-order state
    assert p1 == p2
    assert p1 != PromptConditioner(b, PID, 4).prompts(f"jitter-{f:.2f}", "s/t/e@1", "s/t/e")


def test_jitter_clips_to_image() -> None:
    b = {"s/t/e": ((0.0, 0.0, 0.05, 0.05), (0.9, 0.9, 1.0, 1.0))}
    pc = PromptConditioner(b, PID, 0)
    for t in range(30):
        p = pc.prompts("jitter-0.20", f"s/t/e@{t}", "s/t/e")
        for box in (p.object_box, p.target_box):
            assert all(0.0 <= v <= 1.0 for v in box)


@pytest.mark.parametrize("s", [0.8, 0.9, 1.1, 1.2])
def test_scale_about_centre(s: float) -> None:
    b = {"s/t/e": ((0.4, 0.4, 0.5, 0.6), (0.2, 0.3, 0.3, 0.35))}
    p = PromptConditioner(b, PID, 0).prompts(f"scale-{s}", "s/t/e@4", "s/t/e")
    for new, old in ((p.object_box, b["s/t/e"][0]), (p.target_box, b["s/t/e"][1])):
        n, o = np.array(new), np.array(old)
        np.testing.assert_allclose(n[2:] - n[:2], s * (o[2:] - o[:2]), atol=1e-12)
        np.testing.assert_allclose(n[:2] + n[2:], o[:2] + o[2:], atol=1e-12)


@pytest.mark.parametrize("role", ["object", "target"])
def test_missing_roles_are_absent(role: str) -> None:
    b = boxes(2)
    k = sorted(b)[0]
    p = PromptConditioner(b, PID, 0).prompts(f"missing-{role}", k + "@4", k)
    assert (p.object_box is None) == (role == "object") and (p.target_box is None) == (role == "target")
    po, pt, mask = coordinate_prompts("vision_bbox_and_bbox", [p])
    j = 0 if role == "object" else 1
    assert not mask[0, j] and mask[0, 1 - j]
    assert np.all((po if role == "object" else pt)[0] == 0)
    roles = rendered_roles("vision_bbox_and_bbox", p)
    assert roles is not None and roles[j] is None


def test_variants_coordinates_and_rendering() -> None:
    p = Prompts((0.1, 0.2, 0.3, 0.4), (0.5, 0.5, 0.7, 0.9))
    expect = {
        "bbox": (4, (True, True), None),
        "point": (2, (True, True), None),
        "none": (0, (False, False), None),
        "vision_bbox": (0, (False, False), (True, True)),
        "vision_bbox_and_bbox": (4, (True, True), (True, True)),
        "object_only": (4, (True, False), (True, False)),
        "target_only": (4, (False, True), (False, True)),
    }
    assert set(expect) == set(VARIANTS)
    for v, (width, mask, render) in expect.items():
        po, pt, m = coordinate_prompts(v, [p])
        assert po.shape == pt.shape == (1, width), v
        assert tuple(m[0]) == mask, v
        roles = rendered_roles(v, p)
        assert (roles is None) == (render is None), v
        if roles is not None:
            assert tuple(r is not None for r in roles) == render, v
    po, pt, _ = coordinate_prompts("point", [p])
    np.testing.assert_allclose(po[0], [0.2, 0.3])
    np.testing.assert_allclose(pt[0], [0.6, 0.7])


def test_render_draws_both_colours_with_relative_width() -> None:
    frame = np.zeros((1080, 1920, 3), np.uint8)
    img = render_boxes(frame, (0.1, 0.1, 0.2, 0.2), (0.5, 0.5, 0.6, 0.7))  # object rows 108..215, target from 540
    assert tuple(img[107, 250]) == OBJECT_COLOR  # just above the object box's top edge
    assert tuple(img[539, 1000]) == TARGET_COLOR
    # 18 px at 1080p: ceil(2 * 1920 / 224) = ceil(17.14), rows 90..107, outside the box
    assert (img[90:108, 250] == OBJECT_COLOR).all() and not (img[89, 250] == OBJECT_COLOR).all()
    assert (img[108, 250] == 0).all()  # the box's first row is the frame's
    assert (frame == 0).all()  # the input is not modified
    only_target = render_boxes(frame, None, (0.5, 0.5, 0.6, 0.7))
    assert not (only_target == np.array(OBJECT_COLOR, np.uint8)).all(axis=-1).any()


def test_unknown_condition_suggests() -> None:
    with pytest.raises(ConfigError, match="did you mean 'shuffle-target'"):
        check_condition("shufle-target")
    assert len(CONDITIONS) == 14


def test_jitter_moves_object_and_target_independently() -> None:
    b = {"s/t/e": ((0.4, 0.4, 0.5, 0.5), (0.45, 0.3, 0.55, 0.42))}
    pc = PromptConditioner(b, PID, 0)
    angles = []
    for t in range(40):
        p = pc.prompts("jitter-0.05", f"s/t/e@{t}", "s/t/e")
        moves = [np.add(new[:2], new[2:]) / 2 - np.add(old[:2], old[2:]) / 2
                 for new, old in ((p.object_box, b["s/t/e"][0]), (p.target_box, b["s/t/e"][1]))]
        angles.append([np.arctan2(m[1], m[0]) for m in moves])
    a = np.array(angles)
    diff = np.abs(np.angle(np.exp(1j * (a[:, 0] - a[:, 1]))))
    assert (diff > 1e-6).all()  # never the same direction
    assert np.std(a[:, 0] - a[:, 1]) > 0.5  # and not a fixed offset either: the two directions are unrelated


# ceil(2 max(H, W) / 224), by hand: 3840/224 = 17.1, 2560/224 = 11.4, 512/224 = 2.3, 256/224 = 1.1, 7680/224 = 34.3,
# 1440/224 = 6.4, 448/224 = 2, 200/224 = 0.9
@pytest.mark.parametrize("h, w, width_px", [(1080, 1920, 18), (720, 1280, 12), (144, 256, 3), (72, 128, 2),
                                             (2160, 3840, 35), (1920, 1080, 18), (405, 720, 7), (224, 224, 2),
                                             (100, 100, 1)],
                         ids=["1080p", "720p", "synthetic-small", "synthetic-tiny", "4k", "portrait-1080p", "405p",
                              "encoder-input", "small-square"])
def test_box_line_width_is_exact(h: int, w: int, width_px: int) -> None:
    img = render_boxes(np.zeros((h, w, 3), np.uint8), (0.25, 0.25, 0.75, 0.75), None)
    red = (img == np.array(OBJECT_COLOR, np.uint8)).all(axis=-1)
    col, row = w // 2, h // 2
    y1, x1 = int(np.floor(0.25 * h)), int(np.floor(0.25 * w))  # the box's first row and column
    assert red[:, col].sum() == 2 * width_px  # top and bottom edges
    assert red[row, :].sum() == 2 * width_px  # left and right edges
    assert red[y1 - width_px : y1, col].all() and not red[y1, col] and not red[y1 - width_px - 1, col]
    assert red[row, x1 - width_px : x1].all() and not red[row, x1] and not red[row, x1 - width_px - 1]


def test_outline_width_survives_the_resize_to_the_encoder_input() -> None:
    """The rule's point: at least 2 px along both axes once squashed to 224 x 224, and no wider than needed."""
    assert OUTLINE_INPUT_PX == 224 and RENDERING == 3
    for h, w in ((144, 256), (72, 128), (1080, 1920), (1920, 1080), (405, 720), (480, 640), (224, 224), (113, 500)):
        lw = outline_width(h, w)
        assert lw == outline_width(w, h)  # the longer side decides, whichever it is
        assert lw * OUTLINE_INPUT_PX / max(h, w) >= 2 and lw * OUTLINE_INPUT_PX / min(h, w) >= 2, (h, w)
        assert (lw - 1) * OUTLINE_INPUT_PX / max(h, w) < 2, (h, w)  # the smallest such width
    assert outline_width(1, 1) == outline_width(50, 50) == outline_width(112, 112) == 1  # never 0


def test_synthetic_small_outline_is_3px_on_every_side() -> None:
    """Every pixel of a box drawn on a 256 x 144 frame, by hand: (0.25, 0.25, 0.75, 0.75) covers x 64..191,
    y 36..107, so its 3 px ring is x 61..194, y 33..110 without the box."""
    frame = np.full((144, 256, 3), 7, np.uint8)
    img = render_boxes(frame, (0.25, 0.25, 0.75, 0.75), None)
    red = (img == np.array(OBJECT_COLOR, np.uint8)).all(axis=-1)
    expect = np.zeros((144, 256), bool)
    expect[33:36, 61:195] = True  # top: rows 33, 34, 35
    expect[108:111, 61:195] = True  # bottom: rows 108, 109, 110
    expect[33:111, 61:64] = True  # left: columns 61, 62, 63
    expect[33:111, 192:195] = True  # right: columns 192, 193, 194
    np.testing.assert_array_equal(red, expect)
    assert (img[~expect] == 7).all()  # everything else is the frame, the box's inside too
    # a target box inside the object's: green, 3 px outside it, and never over the object's box
    both = render_boxes(frame, (0.25, 0.25, 0.75, 0.75), (0.5, 0.5, 0.625, 0.75))  # x 128..159, y 72..107
    assert (both[36:108, 64:192] == 7).all()  # the object's box is untouched, the target's ring included
    # a target beside the object: its ring is x 125..162, y 69..110; the part over the object's box is spared
    beside = render_boxes(frame, (0.0, 0.0, 0.5, 0.5), (0.5, 0.5, 0.625, 0.75))  # object x 0..127, y 0..71
    green = (beside == np.array(TARGET_COLOR, np.uint8)).all(axis=-1)
    red = (beside == np.array(OBJECT_COLOR, np.uint8)).all(axis=-1)
    assert not green[:72, :128].any() and (beside[:72, :128] == 7).all()  # the object's box is spared
    assert green[69:72, 131:163].all() and green[75:111, 125:128].all()  # the rest of the target's ring
    assert red[:75, 128:131].all() and red[72:75, :131].all()  # the object's ring drawn last, over the target's
    assert not green[72:108, 128:160].any() and (beside[75:108, 131:160] == 7).all()  # inside the target: only
    # the object's ring, which may cross it


def test_a_zero_width_box_keeps_one_pixel_column_inside_its_outline() -> None:
    """A degenerate box (x1 == x2) still covers one column: it is drawn, and that column is the frame's."""
    frame = np.full((144, 256, 3), 7, np.uint8)
    img = render_boxes(frame, (0.5, 0.25, 0.5, 0.75), None)  # column 128, rows 36..107
    red = (img == np.array(OBJECT_COLOR, np.uint8)).all(axis=-1)
    assert (img[36:108, 128] == 7).all() and red[36:108, 125:128].all() and red[36:108, 129:132].all()
    assert not red[36:108, 132].any() and red[33:36, 125:132].all() and red.sum() == 7 * 78 - 72


def test_an_outline_leaving_the_image_is_clipped_at_the_border() -> None:
    img = render_boxes(np.zeros((144, 256, 3), np.uint8), (0.0, 0.0, 0.25, 0.25), None)  # x 0..63, y 0..35
    red = (img == np.array(OBJECT_COLOR, np.uint8)).all(axis=-1)
    expect = np.zeros((144, 256), bool)
    expect[0:39, 64:67] = True
    expect[36:39, 0:67] = True
    np.testing.assert_array_equal(red, expect)


def test_no_pixel_inside_a_box_of_a_synthetic_root_changes(tiny_root: Path) -> None:
    """For every episode of a synthetic root, the rendered first frame equals the raw one inside the object's box
    (both boxes drawn) and inside the target's (drawn alone, and beside the object wherever the object's ring
    does not reach)."""
    from spvtp_bench.data.dataset import EgoSPTDataset, EpisodeReader

    ds = EgoSPTDataset(tiny_root, frames=False)
    n = 0
    for ep in ds.episodes:
        frame = EpisodeReader(ep, ds.config).first_frame_source_resolution()
        H, W = frame.shape[:2]
        obj, tgt = (tuple(float(v) for v in np.asarray(b, np.float32)) for b in ep.annotation.normalised())
        both = render_boxes(frame, obj, tgt)
        c1, r1, c2, r2 = box_pixels(obj, H, W)
        np.testing.assert_array_equal(both[r1:r2, c1:c2], frame[r1:r2, c1:c2])
        assert (both != frame).any(), ep.key  # and something was drawn
        alone = render_boxes(frame, None, tgt)
        t1, s1, t2, s2 = box_pixels(tgt, H, W)
        np.testing.assert_array_equal(alone[s1:s2, t1:t2], frame[s1:s2, t1:t2])
        n += 1
    assert n >= 4


def test_scale_reaching_the_image_edge_is_clipped() -> None:
    b = {"s/t/e": ((0.9, 0.0, 1.0, 0.1), (0.02, 0.45, 0.12, 0.55))}
    pc = PromptConditioner(b, PID, 0)
    p = pc.prompts("scale-1.2", "s/t/e@4", "s/t/e")
    np.testing.assert_allclose(p.object_box, (0.89, 0.0, 1.0, 0.11), atol=1e-12)  # 1.01 and -0.01 clipped
    np.testing.assert_allclose(p.target_box, (0.01, 0.44, 0.13, 0.56), atol=1e-12)  # inside: not clipped
    p = pc.prompts("scale-0.8", "s/t/e@4", "s/t/e")
    np.testing.assert_allclose(p.object_box, (0.91, 0.01, 0.99, 0.09), atol=1e-12)
    img = render_boxes(np.zeros((100, 100, 3), np.uint8), pc.prompts("scale-1.2", "s/t/e@4", "s/t/e").object_box, None)
    red = (img == np.array(OBJECT_COLOR, np.uint8)).all(axis=-1)
    # the box covers x 89..99, y 0..10: its ring below (y 11) and left (x 88) is drawn, the rest leaves the image
    assert red[11, 88:].all() and red[:12, 88].all() and not red[:11, 89:].any()


def test_the_drawn_variants_are_those_that_render_a_role() -> None:
    """``submission.DRAWN_VARIANTS`` (what records a rendering version) is the variants' own rule."""
    from spvtp_bench.harness.prompts import VARIANTS
    from spvtp_bench.submission import DRAWN_VARIANTS

    assert DRAWN_VARIANTS == {v for v, (obj, tgt, *_) in VARIANTS.items() if obj or tgt}
