"""Claims on results: a tie is the best, an interval in scene k is over scene k's samples, and interventions
spread over two results folders take no one folder's correct prompt."""

from __future__ import annotations

from pathlib import Path

import pytest

from spvtp_bench.reporting.paper import claims as cl
from spvtp_bench.reporting.paper.results import load_results
from tests.reporting.paper_fakes import SCENES, fake_score_folder


@pytest.mark.parametrize(("v", "better", "want"), [
    ({"a": 1.0, "b": 1.0, "c": 2.0}, "lower", True),  # a tie for the lowest
    ({"a": 2.0, "b": 2.0, "c": 1.0}, "higher", True),  # a tie for the highest
    ({"a": 1.0, "b": 0.5, "c": 2.0}, "lower", False),
    ({"a": 1.0, "b": 1.5, "c": 2.0}, "higher", False),
    ({"a": 0.5, "b": 1.0, "c": 2.0}, "lower", True),
    ({"a": 3.0, "b": 1.0}, "higher", True),
], ids=["tie-lower", "tie-higher", "beaten-lower", "beaten-higher", "alone-lower", "alone-higher"])
def test_best_counts_a_tie_as_best(v: dict, better: str, want: bool) -> None:
    assert cl.best(v, "a", ["a", "b", "c"], better) is want


def test_best_is_unknown_without_values() -> None:
    assert cl.best({"b": 1.0}, "a", ["b"], "lower") is None and cl.best({"a": 1.0}, "a", ["b"], "lower") is None


def _located(res: object, scope: str) -> cl.Located:
    return cl.Located(res, None, "correct", "fde_cm", scope, None, None)  # type: ignore[arg-type]


@pytest.mark.parametrize("k", [1, 2, 3])
def test_a_scene_interval_is_over_that_scenes_samples(tmp_path: Path, k: int) -> None:
    """``scene:k`` is the k-th scene (1-based) of the results: its delta is the mean difference over the samples
    of that scene only, and its episode count that scene's."""
    a_path, dfa = fake_score_folder(tmp_path / "a", "vision_bbox_and_bbox", seed=1, own_seed=5, n_episodes=12)
    b_path, dfb = fake_score_folder(tmp_path / "b", "none", {"correct": 2.0}, seed=1, own_seed=6, n_episodes=12)
    a, b = load_results(str(a_path)), load_results(str(b_path))
    assert a.scenes == SCENES
    r = cl.paired_interval(_located(a, f"scene:{k}"), _located(b, f"scene:{k}"), resamples=200, seed=0)
    assert isinstance(r, dict), r
    scene = SCENES[k - 1]
    want = dfa[dfa.scene == scene].fde_cm.mean() - dfb[dfb.scene == scene].fde_cm.mean()
    assert r["delta"] == pytest.approx(want, abs=1e-9)
    assert r["n_episodes"] == dfa[dfa.scene == scene].episode_key.nunique() == 4
    assert r["n_samples"] == int((dfa[dfa.seed == 0].scene == scene).sum())
    assert r["ci_low"] <= r["delta"] <= r["ci_high"]


def test_a_scene_beyond_the_results_has_no_interval(tmp_path: Path) -> None:
    a_path, _ = fake_score_folder(tmp_path / "a", "vision_bbox_and_bbox", n_episodes=6)
    a = load_results(str(a_path))
    assert "has no scene 4" in str(cl.paired_interval(_located(a, "scene:4"), _located(a, "scene:4"), 10, 0))


CONDS_ONE = {"correct": 0.0, "shuffle-object": 1.0}
CONDS_TWO = {"correct": 0.0, "shuffle-target": 2.0}


def test_interventions_from_two_folders_pair_with_neither(tmp_path: Path) -> None:
    """The shuffled object's row comes from one folder and the shuffled target's from another: there is no single
    checkpoint whose correct prompt pairs with both, so the matcher stays as it was (no folder's correct prompt
    stands in for the BBox + visual row)."""
    one, _ = fake_score_folder(tmp_path / "one", "vision_bbox_and_bbox", CONDS_ONE, seeds=(41,))
    two, _ = fake_score_folder(tmp_path / "two", "vision_bbox_and_bbox", CONDS_TWO, seeds=(42,))
    loaded = [load_results(str(one)), load_results(str(two))]
    m = cl.Matcher(loaded)
    t = cl.load_paper_table("phase-analysis")
    assert m.for_row(t, None, "Shuffled object") is loaded[0] and m.for_row(t, None, "Shuffled target") is loaded[1]
    claim = next(iter(cl.select(["ph-object-acquisition-target-delivery"])))
    kept = cl.paired_matcher(claim, m)
    assert kept is m and kept.paired is None
    # the same interventions in one folder (with its correct prompt) do pair with it
    both, _ = fake_score_folder(tmp_path / "both", "vision_bbox_and_bbox", {**CONDS_ONE, **CONDS_TWO}, seeds=(43,))
    m2 = cl.Matcher([load_results(str(both))])
    assert cl.paired_matcher(claim, m2).paired is m2.results[0]
