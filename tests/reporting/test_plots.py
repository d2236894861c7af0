"""Figures: stitching against an independent SE(3) composition, each figure's axes and data, the command."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from click.testing import CliRunner

from spvtp_bench.cli import main
from spvtp_bench.geometry import actions_from_relative, matrix_from_rot6d, relative_pose, rotation_about_axis
from spvtp_bench.reporting import figures as plots
from spvtp_bench.submission import load_gt, write_predictions
from tests.reporting.fake_submissions import noisy

pytest.importorskip("matplotlib")


def run(*args: str) -> tuple[int, str]:
    r = CliRunner().invoke(main, list(args))
    return r.exit_code, r.output


def poses(positions: np.ndarray, rotations: np.ndarray) -> np.ndarray:
    T = np.tile(np.eye(4), (len(positions), 1, 1))
    T[:, :3, :3] = rotations
    T[:, :3, 3] = positions
    return T


@pytest.fixture(scope="module")
def perfect(tiny_gt: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The ground truth written as predictions (seed 42)."""
    gt = load_gt(tiny_gt)
    return write_predictions(tmp_path_factory.mktemp("perfect") / "p.parquet", gt.sample_ids, gt.actions,
                             gt.protocol_id, "perfect", seed=42, variant="bbox")


# ----------------------------------------------------------------------------------------------------------
# stitching


def test_stitching_puts_a_perfect_prediction_on_the_ground_truth(tiny_gt: Path) -> None:
    gt = load_gt(tiny_gt)
    H = gt.horizon
    for key, ep in gt.episodes.items():
        rows = np.flatnonzero(gt.episode_keys == key)
        t = gt.t[rows]
        P, R = ep["positions"], ep["rotations"]
        future = t[:, None] + np.arange(1, H + 1)
        # float64 relative actions of the ground truth: exactly back on it
        T = poses(P, R)
        exact = actions_from_relative(relative_pose(T[t][:, None], T[future]), ep["gripper_m"][future])
        np.testing.assert_allclose(plots.stitch_chunks(P, R, t, exact), P[future], rtol=0, atol=1e-12)
        # the bundle's float32 targets: on it within float32 rounding
        np.testing.assert_allclose(plots.stitch_chunks(P, R, t, gt.actions[rows]), P[future], rtol=0, atol=2e-6)
        steps, stitched = plots.stitch_episode(P, R, t[::-1], gt.actions[rows][::-1])  # any order
        assert steps[0] == t.min() + 1 and steps[-1] == t.max() + H
        np.testing.assert_allclose(stitched, P[steps], rtol=0, atol=2e-6)


def test_stitch_chunks_is_the_se3_composition() -> None:
    """Reference: build T_t @ T_rel with 4x4 matrices, one chunk and step at a time."""
    rng = np.random.default_rng(0)
    M, H = 30, 5
    P = rng.normal(0, 0.3, (M, 3))
    R = rotation_about_axis(rng.normal(size=(M, 3)), rng.uniform(0, 3, M))
    t = np.array([0, 4, 7, 20])
    chunks = np.concatenate([rng.normal(0, 0.1, (4, H, 3)), rng.normal(size=(4, H, 6)), np.full((4, H, 1), 0.05)], axis=-1)
    got = plots.stitch_chunks(P, R, t, chunks)
    for i, ti in enumerate(t):
        Tt = np.eye(4)
        Tt[:3, :3], Tt[:3, 3] = R[ti], P[ti]
        for h in range(H):
            Trel = np.eye(4)
            Trel[:3, :3], Trel[:3, 3] = matrix_from_rot6d(chunks[i, h, 3:9]), chunks[i, h, :3]
            np.testing.assert_allclose(got[i, h], (Tt @ Trel)[:3, 3], atol=1e-12)


def test_stitch_episode_takes_the_latest_chunk_and_leaves_gaps() -> None:
    M, H = 20, 4
    P, R = np.zeros((M, 3)), np.tile(np.eye(3), (M, 1, 1))
    t = np.array([0, 2, 10])
    chunks = np.zeros((3, H, 10))
    chunks[..., 0] = np.array([1.0, 2.0, 3.0])[:, None]  # chunk k puts x = k + 1
    steps, s = plots.stitch_episode(P, R, t, chunks)
    assert steps.tolist() == list(range(1, 15))
    x = dict(zip(steps.tolist(), s[:, 0].tolist()))
    assert [x[k] for k in (1, 2)] == [1.0, 1.0]
    assert [x[k] for k in range(3, 7)] == [2.0] * 4
    assert all(np.isnan(x[k]) for k in range(7, 11))  # no chunk covers 7..10
    assert [x[k] for k in range(11, 15)] == [3.0] * 4


# ----------------------------------------------------------------------------------------------------------
# the figures' content


def _lines(ax: Any) -> list[np.ndarray]:
    return [np.asarray(line.get_ydata(), dtype=float) for line in ax.get_lines()]


def test_horizon_figure_axes_and_data() -> None:
    rng = np.random.default_rng(0)
    curves = {"a": rng.random((16, 3)), "b": rng.random((16, 3))}
    fig = plots.horizon_figure(curves)
    assert [ax.get_title() for ax in fig.axes] == list(plots.HORIZON_LABELS)
    for j, ax in enumerate(fig.axes):
        ys = _lines(ax)
        assert len(ys) == 2
        np.testing.assert_array_equal(ys[0], curves["a"][:, j])
        np.testing.assert_array_equal(ys[1], curves["b"][:, j])
        assert ax.get_lines()[0].get_xdata().tolist() == list(range(1, 17))
    (legend,) = fig.legends  # one legend for the figure, below the panels: none over a curve
    assert [t.get_text() for t in legend.get_texts()] == ["a", "b"] and fig.axes[0].get_legend() is None


def test_interventions_figure_axes_and_data() -> None:
    effects = {"m": {"swap": {"delta": 2.0, "ci_low": 1.5, "ci_high": 2.5},
                     "missing-target": {"delta": -0.1, "ci_low": -0.4, "ci_high": 0.3}}}
    fig = plots.interventions_figure(effects)
    (ax,) = fig.axes
    assert [t.get_text() for t in ax.get_yticklabels()] == ["swap", "missing-target"]
    (container,) = ax.containers
    np.testing.assert_allclose(container.lines[0].get_xdata(), [2.0, -0.1])
    segs = container.lines[2][0].get_segments()
    np.testing.assert_allclose([[s[0][0], s[1][0]] for s in segs], [[1.5, 2.5], [-0.4, 0.3]])


def test_episode_figure_of_a_perfect_prediction(tiny_gt: Path, tiny_root: Path) -> None:
    gt = load_gt(tiny_gt)
    key = sorted(gt.episodes)[0]
    ep = gt.episodes[key]
    rows = np.flatnonzero(gt.episode_keys == key)
    steps, stitched = plots.stitch_episode(ep["positions"], ep["rotations"], gt.t[rows], gt.actions[rows])
    frame = plots.first_frame_with_prompts(plots.source_episode(tiny_root, key))
    fig = plots.episode_figure(key, ep["positions"], steps, stitched, frame, model="perfect")
    img_ax, ax3, err_ax = fig.axes
    assert img_ax.get_images()[0].get_array().shape == frame.shape
    gt_line, pred_line = ax3.get_lines()
    np.testing.assert_allclose(np.asarray(gt_line.get_data_3d()).T, ep["positions"] * 100)
    np.testing.assert_allclose(np.asarray(pred_line.get_data_3d()).T, stitched * 100)
    (err,) = _lines(err_ax)
    assert err.shape == steps.shape and err.max() < 1e-3  # cm
    assert "ground-truth pose" in fig._suptitle.get_text()


def test_chunk_figure_errors_per_step(tiny_gt: Path, tiny_root: Path) -> None:
    gt = load_gt(tiny_gt)
    pred = noisy(gt, 0, 0.02)[0]
    key = str(gt.episode_keys[0])
    ep = plots.source_episode(tiny_root, key)
    fig = plots.chunk_figure(str(gt.sample_ids[0]), plots.first_frame_with_prompts(ep),
                             plots.frame_at_step(ep, int(gt.t[0])), pred, gt.actions[0])
    first, current, ax3, pos, rot, grip = fig.axes
    assert first.get_images() and current.get_images()
    assert current.get_images()[0].get_array().shape == plots.frame_at_step(ep, int(gt.t[0])).shape
    (p,) = _lines(pos)
    np.testing.assert_allclose(p, np.linalg.norm(pred[:, :3] - gt.actions[0][:, :3], axis=1) * 100, rtol=1e-6)
    (g,) = _lines(grip)
    np.testing.assert_allclose(g, np.abs(pred[:, 9] - gt.actions[0][:, 9]) * 1000, rtol=1e-5)
    (r,) = _lines(rot)
    assert r.shape == (gt.horizon,) and np.all(r < 1e-2)  # the rotation was not perturbed
    np.testing.assert_allclose(np.asarray(ax3.get_lines()[1].get_data_3d()).T, pred[:, :3] * 100)


def test_phases_figure_shades_the_phases_and_draws_the_truth(tiny_gt: Path, tiny_root: Path, tmp_path: Path) -> None:
    from spvtp_bench.analysis.segmentation import segment_bundle

    gt = load_gt(tiny_gt)
    key = sorted(gt.episodes)[0]
    seg = segment_bundle(gt).episodes[key]
    truth = plots.synthetic_truth(tiny_root, key)
    assert truth is not None and set(truth) >= {"pick_contact", "place_contact", "grasp_onset"}
    ep = gt.episodes[key]
    fig = plots.phases_figure(key, ep["gripper_m"], np.ones(len(ep["gripper_m"])), seg.five.boundaries,
                              {"pick": seg.contacts.pick_step, "apex": seg.contacts.apex_step,
                               "place": seg.contacts.place_step}, truth=truth)
    top, bottom = fig.axes
    assert len(top.patches) == 5  # one shaded span per phase
    spans = [p.get_x() + 0.5 for p in top.patches]
    assert spans == [0, *seg.five.boundaries]
    vlines = [ln for ln in top.get_lines()[1:]]
    assert len(vlines) == 3 + len(truth) and sum(ln.get_linestyle() == "--" for ln in vlines) == len(truth)
    np.testing.assert_allclose(_lines(top)[0], ep["gripper_m"] * 1000)
    assert plots.synthetic_truth(tmp_path, key) is None


def test_prompts_figure_panels(tiny_root: Path, tiny_manifest_path: Path) -> None:
    from spvtp_bench.harness.prompts import VARIANTS, Prompts

    frame = np.zeros((72, 128, 3), np.uint8)
    panels = {"correct": {"prompts": Prompts((0.1, 0.1, 0.3, 0.3), (0.5, 0.5, 0.9, 0.8))},
              "missing-target": {"prompts": Prompts((0.1, 0.1, 0.3, 0.3), None)}}
    fig = plots.prompts_figure(frame, panels, list(VARIANTS), ["correct", "missing-target"])
    assert len(fig.axes) == 2 * len(VARIANTS)
    by = {(ax.get_subplotspec().rowspan.start, list(VARIANTS)[ax.get_subplotspec().colspan.start]): ax for ax in fig.axes}
    assert len(by[0, "bbox"].patches) == 2 and len(by[1, "bbox"].patches) == 1  # dashed coordinate boxes
    assert len(by[0, "none"].patches) == 0 and not by[0, "none"].get_lines()
    assert len(by[0, "point"].get_lines()) == 2  # points, not boxes
    drawn = by[0, "vision_bbox"].get_images()[0].get_array()
    assert drawn.any() and not by[0, "bbox"].get_images()[0].get_array().any()  # only visual variants draw
    assert not np.array_equal(by[0, "target_only"].get_images()[0].get_array(), drawn)


def test_same_figure_same_bytes(tmp_path: Path) -> None:
    curves = {"a": np.linspace(0, 1, 48).reshape(16, 3)}
    a = plots.save_figure(plots.horizon_figure(curves), tmp_path / "a", "h")
    b = plots.save_figure(plots.horizon_figure(curves), tmp_path / "b", "h")
    for x, y in zip(a, b):
        assert x.read_bytes() == y.read_bytes(), x.name
    assert a[0].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and a[1].read_bytes()[:5] == b"%PDF-"


# ----------------------------------------------------------------------------------------------------------
# the command


def test_plot_every_kind(perfect: Path, tiny_gt: Path, tiny_root: Path, tiny_manifest_path: Path,
                         lb_submissions: Path, tmp_path: Path) -> None:
    gt = load_gt(tiny_gt)
    out = tmp_path / "figs"
    key = sorted(gt.episodes)[0]
    for args, stem in (
        (["episode", str(perfect), "--data-root", str(tiny_root)], f"episode-{key.replace('/', '_')}"),
        (["chunk", str(perfect), "--data-root", str(tiny_root)], "chunk-"),
        (["horizon", str(lb_submissions / "alpha"), str(lb_submissions / "delta"), "--gt", str(tiny_gt)], "horizon"),
        (["interventions", str(lb_submissions / "alpha"), "--gt", str(tiny_gt), "--resamples", "1000"], "interventions"),
    ):
        code, text = run("plot", *args, "--out", str(out))
        assert code == 0, text
        pngs = [p for p in out.glob(f"{stem}*.png")]
        assert pngs and all(p.with_suffix(".pdf").is_file() for p in pngs), (stem, text)
    code, text = run("plot", "phases", str(tiny_gt), "--data-root", str(tiny_root), "--out", str(out))
    assert code == 0 and list(out.glob("phases-*.png")), text
    code, text = run("plot", "prompts", str(tiny_root), "--manifest", str(tiny_manifest_path), "--out", str(out))
    assert code == 0 and list(out.glob("prompts-*.pdf")), text


@pytest.mark.parametrize("args, message", [
    (["episode", "{perfect}", "--episode", "scene9/nope/ep"], "is not a validation episode"),
    (["episode", "{perfect}", "--condition", "swap"], "no rows under condition 'swap'"),
    (["chunk", "{perfect}", "--seed", "7"], "no seed 7"),
    (["interventions", "{perfect}"], "no prompt conditions besides 'correct'"),
], ids=["episode", "condition", "seed", "no-conditions"])
def test_plot_user_errors(perfect: Path, tmp_path: Path, args: list[str], message: str) -> None:
    code, text = run("plot", *[a.format(perfect=perfect) for a in args], "--out", str(tmp_path))
    assert code == 2 and message in text and "Traceback" not in text


def test_plot_without_matplotlib_says_how_to_get_it(perfect: Path, tmp_path: Path,
                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(plots, "available", lambda: False)
    code, text = run("plot", "horizon", str(perfect), "--out", str(tmp_path))
    assert code == 2 and "spvtp-bench[plots]" in text


def _submission_with_interventions_folder(d: Path, gt: Any) -> Path:
    """A submission as a new user makes it: predict's seed0.parquet, and interventions' files in interventions/
    (its correct.parquet holds exactly seed0.parquet's rows)."""
    import json

    from tests.reporting.fake_submissions import card

    d.mkdir(parents=True)
    (d / "submission.json").write_text(json.dumps(card("mine", training_seeds=[0])))
    acts = noisy(gt, 1, 0.02)
    write_predictions(d / "seed0.parquet", gt.sample_ids, acts, gt.protocol_id, "mine", seed=0, variant="bbox")
    (d / "interventions").mkdir()
    write_predictions(d / "interventions" / "correct.parquet", gt.sample_ids, acts, gt.protocol_id, "mine", seed=0,
                      condition="correct", variant="bbox")
    write_predictions(d / "interventions" / "swap.parquet", gt.sample_ids, noisy(gt, 2, 0.05), gt.protocol_id, "mine",
                      seed=0, condition="swap", variant="bbox")
    return d


def test_plot_interventions_reads_a_submission_folder_as_the_leaderboard(tiny_gt: Path, tmp_path: Path,
                                                                         lb_submissions: Path) -> None:
    gt = load_gt(tiny_gt)
    sub = _submission_with_interventions_folder(tmp_path / "subs" / "mine", gt)
    assert [f.relative_to(sub).as_posix() for f in plots.model_files(sub)] == \
        ["interventions/correct.parquet", "interventions/swap.parquet"]  # seed0.parquet: the same rows, once
    code, text = run("plot", "interventions", str(lb_submissions / "alpha"), str(sub), "--gt", str(tiny_gt),
                     "--resamples", "1000", "--out", str(tmp_path / "figs"))
    assert code == 0, text
    assert (tmp_path / "figs" / "interventions.png").is_file()


def test_plot_interventions_refuses_a_model_with_nothing_to_draw(perfect: Path, tiny_gt: Path, tmp_path: Path,
                                                                 lb_submissions: Path) -> None:
    """A model with only the correct prompt was drawn as a legend entry without markers, exit 0."""
    code, text = run("plot", "interventions", str(lb_submissions / "alpha"), str(perfect), "--gt", str(tiny_gt),
                     "--resamples", "1000", "--out", str(tmp_path / "figs"))
    assert code == 2 and "Traceback" not in text, text
    (line,) = [ln for ln in text.splitlines() if ln.startswith("error:")]
    assert "model 'perfect (bbox)' has no prompt conditions besides 'correct': nothing to draw" in line
    assert str(perfect) in line
    assert not (tmp_path / "figs" / "interventions.png").exists()


def test_plot_episode_of_two_models_names_the_plots_that_compare(perfect: Path, tiny_gt: Path, tmp_path: Path) -> None:
    gt = load_gt(tiny_gt)
    other = write_predictions(tmp_path / "o.parquet", gt.sample_ids, noisy(gt, 3, 0.02), gt.protocol_id, "other",
                              seed=42, variant="bbox")
    code, text = run("plot", "episode", str(perfect), str(other), "--gt", str(tiny_gt), "--out", str(tmp_path / "f"))
    assert code == 2 and "Traceback" not in text
    (line,) = [ln for ln in text.splitlines() if ln.startswith("error:")]
    assert "`plot episode` draws one model" in line and "plot horizon A B" in line and "score" not in line


def test_plot_horizon_labels_a_submission_by_its_card_and_refuses_a_model_twice(
        perfect: Path, tiny_gt: Path, tmp_path: Path) -> None:
    gt = load_gt(tiny_gt)
    sub = _submission_with_interventions_folder(tmp_path / "subs" / "mine", gt)
    import json

    card = json.loads((sub / "submission.json").read_text())
    card["model"] = "My Model v2"
    (sub / "submission.json").write_text(json.dumps(card))
    preds = plots.load_model(sub, gt)
    assert plots.model_label(sub, preds, []) == "My Model v2"
    assert plots.model_label(sub, preds, ["My Model v2"]) == "My Model v2 [mine]"
    code, text = run("plot", "horizon", str(perfect), str(perfect), "--gt", str(tiny_gt), "--out", str(tmp_path / "f"))
    assert code == 2 and "the same model is given twice" in text and "Traceback" not in text
    code, text = run("plot", "interventions", str(sub), str(sub), "--gt", str(tiny_gt), "--resamples", "1000",
                     "--out", str(tmp_path / "f"))
    assert code == 2 and "the same model is given twice" in text
