"""The static leaderboard: submissions, refusals, tiers checked against a brute-force reference and against
``compare``, the page's escaping and determinism, the cache, and the two commands."""

from __future__ import annotations

import itertools
import json
import re
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from click.testing import CliRunner

from spvtp_bench.cli import main
from spvtp_bench.reporting import leaderboard as lb
from spvtp_bench.scoring import compare, score
from spvtp_bench.stats.bootstrap import paired_bootstrap
from spvtp_bench.submission import load_gt, write_predictions
from tests.reporting.fake_submissions import RELIANCE, RESAMPLES, SEEDS, SPECIAL_NAME, card, noisy, write_submission


def run(*args: str) -> tuple[int, str]:
    r = CliRunner().invoke(main, list(args))
    return r.exit_code, r.output  # stdout and stderr


def entry(board: Any, folder: str) -> dict[str, Any]:
    return next(e for e in board.data["entries"] if e["folder"] == folder)


# ----------------------------------------------------------------------------------------------------------
# the tier rule, on hand-made matrices


def reference_tiers(indistinct: np.ndarray) -> list[int]:
    """The rule read literally: cut after k iff every pair across the cut is distinct (brute force)."""
    n = len(indistinct)
    cuts = [all(not indistinct[i, j] for i in range(k + 1) for j in range(k + 1, n)) for k in range(n - 1)]
    out, t = [0], 0
    for k in range(n - 1):
        t += int(cuts[k])
        out.append(t)
    return out


def sym(n: int, same: list[tuple[int, int]]) -> np.ndarray:
    m = np.eye(n, dtype=bool)
    for i, j in same:
        m[i, j] = m[j, i] = True
    return m


@pytest.mark.parametrize("n, same, expected", [
    (4, [], [0, 1, 2, 3]),
    (4, [(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)], [0, 0, 0, 0]),
    (4, [(1, 2)], [0, 1, 1, 2]),
    (4, [(0, 1), (1, 2)], [0, 0, 0, 1]),  # a chain: 0 ~ 1 ~ 2 share a tier although 0 and 2 differ
    (5, [(0, 2)], [0, 0, 0, 1, 2]),  # a pair that skips a position pulls it in
    (1, [], [0]),
], ids=["all-distinct", "all-tied", "middle-pair", "chain", "skip", "single"])
def test_tiers(n: int, same: list[tuple[int, int]], expected: list[int]) -> None:
    m = sym(n, same)
    assert lb.tiers(m) == expected == reference_tiers(m)


def test_tiers_match_the_brute_force_rule_on_random_matrices() -> None:
    rng = np.random.default_rng(0)
    for _ in range(200):
        n = int(rng.integers(1, 8))
        upper = np.triu(rng.random((n, n)) < 0.3, 1)
        m = upper | upper.T | np.eye(n, dtype=bool)
        t = lb.tiers(m)
        assert t == reference_tiers(m)
        for i, j in zip(*np.nonzero(m)):
            assert t[i] == t[j]  # every indistinct pair shares a tier


@pytest.mark.parametrize("tier_of, ranks", [([0, 1, 2], [1, 2, 3]), ([0, 0, 1], [1, 1, 3]), ([0, 1, 1, 2], [1, 2, 2, 4])],
                         ids=["distinct", "tie-first", "tie-middle"])
def test_tier_ranks_are_competition_ranks(tier_of: list[int], ranks: list[int]) -> None:
    assert lb.tier_ranks(tier_of) == ranks


# ----------------------------------------------------------------------------------------------------------
# paired differences: stacked bootstrap equals one call per pair


def test_stacked_pairs_equal_single_bootstrap_calls() -> None:
    rng = np.random.default_rng(1)
    n, S = 60, 3
    ep = np.sort(rng.integers(0, 12, n))
    ep = np.unique(ep, return_inverse=True)[1]
    seeds = (0, 1, 42)
    models = [(seeds, rng.normal(k, 1.0, (S, n))) for k in range(4)]
    other = ((0, 7), rng.normal(0, 1.0, (2, n)))  # shares seed 0 with the others
    lone = ((99,), rng.normal(0, 1.0, (1, n)))  # shares no seed
    pairs = [(models[0], models[1]), (models[2], models[3]), (models[0], other), (models[1], lone)]
    got = lb.paired_differences(pairs, ep, 1000, 3)
    for (a, b), r in zip(pairs[:2], got[:2]):
        ref = paired_bootstrap(a[1][..., None], b[1][..., None], ep, n_resamples=1000, seed=3)
        assert (r.delta, r.ci_low, r.ci_high) == pytest.approx((ref.point[0], ref.lo[0], ref.hi[0]), rel=1e-12, abs=1e-12)
        assert r.paired_on == "seeds 0, 1, 42"
    ref = paired_bootstrap(models[0][1][[0]][..., None], other[1][[0]][..., None], ep, n_resamples=1000, seed=3)
    assert got[2].ci_low == pytest.approx(ref.lo[0], rel=1e-12) and got[2].paired_on == "seeds 0"
    ref = paired_bootstrap(models[1][1].mean(0, keepdims=True)[..., None], lone[1][..., None], ep, n_resamples=1000, seed=3)
    assert got[3].ci_high == pytest.approx(ref.hi[0], rel=1e-12) and "no common seed" in got[3].paired_on


# ----------------------------------------------------------------------------------------------------------
# the built leaderboard


def test_ranks_ties_and_order(lb_built: tuple[Any, Path]) -> None:
    board, _ = lb_built
    view = board.data["rankings"]["all|correct"]
    by_folder = {e["id"]: e["folder"] for e in board.data["entries"]}
    assert [by_folder[i] for i in view["order"]] == ["alpha", "beta", "gamma", "delta"]  # beta/gamma tie: by name
    ranks = {by_folder[i]: r for i, r in view["rank"].items()}
    assert ranks == {"alpha": 1, "beta": 2, "gamma": 2, "delta": 4}
    tie = next(p for p in view["pairs"] if {by_folder[p["a"]], by_folder[p["b"]]} == {"beta", "gamma"})
    assert tie["delta"] == 0.0 and not tie["excludes_zero"]
    assert view["few_episodes"] and view["n_episodes"] == 6


def test_every_view_follows_the_rule(lb_built: tuple[Any, Path]) -> None:
    """Order by mean, every pair's interval, tiers by the brute-force rule: checked on every view."""
    board, _ = lb_built
    views = {e["id"]: e["views"] for e in board.data["entries"]}
    assert set(board.data["rankings"]) == {f"{s}|{c}" for s in board.data["scopes"] for c in board.data["conditions"]}
    for key, view in board.data["rankings"].items():
        order = view["order"]
        means = [views[i][key]["metrics"]["fde_cm"] for i in order]
        assert means == sorted(means)
        pos = {i: k for k, i in enumerate(order)}
        m = np.eye(len(order), dtype=bool)
        assert len(view["pairs"]) == len(order) * (len(order) - 1) // 2
        for p in view["pairs"]:
            assert pos[p["a"]] < pos[p["b"]]
            assert p["excludes_zero"] == (p["ci_low"] > 0 or p["ci_high"] < 0)
            m[pos[p["a"]], pos[p["b"]]] = m[pos[p["b"]], pos[p["a"]]] = not p["excludes_zero"]
        tiers = reference_tiers(m)
        assert [view["tier"][i] for i in order] == tiers
        assert [view["rank"][i] for i in order] == lb.tier_ranks(tiers)
    assert list(board.data["rankings"]["all|swap"]["order"]) == [entry(board, "alpha")["id"]]


def test_pair_intervals_are_what_compare_gives(lb_built: tuple[Any, Path], lb_submissions: Path, tiny_gt: Path) -> None:
    board, _ = lb_built
    view = board.data["rankings"]["all|correct"]
    folder = {e["id"]: e["folder"] for e in board.data["entries"]}
    scene = board.data["scopes"][1]
    in_scene = {(p["a"], p["b"]): p for p in board.data["rankings"][f"{scene}|correct"]["pairs"]}
    for p in view["pairs"][:2]:
        full = compare(lb_submissions / folder[p["a"]], lb_submissions / folder[p["b"]], gt_dir=tiny_gt,
                       resamples=RESAMPLES, seed=0, allow_few_episodes=True,
                       groups=lambda gt: {scene: gt.scenes == scene})
        ref = full["metrics"]["fde_cm"]
        for k in ("delta", "ci_low", "ci_high"):
            assert p[k] == pytest.approx(ref[k], rel=1e-9, abs=1e-12), k
        assert p["excludes_zero"] == ref["excludes_zero"]
        ref = full["groups"][scene]["metrics"]["fde_cm"]  # a scene view: compare's group bootstrap on that scene
        mine = in_scene.get((p["a"], p["b"])) or in_scene[(p["b"], p["a"])]
        sign = 1 if (p["a"], p["b"]) in in_scene else -1
        assert sign * mine["delta"] == pytest.approx(ref["delta"], rel=1e-9, abs=1e-12)
        lo, hi = (ref["ci_low"], ref["ci_high"]) if sign == 1 else (-ref["ci_high"], -ref["ci_low"])
        assert (mine["ci_low"], mine["ci_high"]) == pytest.approx((lo, hi), rel=1e-9, abs=1e-12)


def test_prompt_reliance_is_what_compare_gives(lb_built: tuple[Any, Path], lb_submissions: Path, tiny_gt: Path) -> None:
    """All scenes and each scene: the columns of a view come from that view's samples (``compare``'s groups)."""
    board, _ = lb_built
    alpha = entry(board, "alpha")
    assert set(alpha["reliance"]) == set(board.data["scopes"])
    assert all(set(alpha["reliance"][s]) == set(RELIANCE) for s in board.data["scopes"])
    assert all(entry(board, "beta")["reliance"][s] == {} for s in board.data["scopes"])
    scenes = board.data["scopes"][1:]
    for cond in ("swap", "missing-target"):
        full = compare(lb_submissions / "alpha", lb_submissions / "alpha", gt_dir=tiny_gt, resamples=RESAMPLES, seed=0,
                       condition=cond, condition_b="correct", allow_few_episodes=True,
                       groups=lambda gt: {s: gt.scenes == s for s in scenes})
        ref = full["metrics"]["fde_cm"]
        r = alpha["reliance"]["all"][cond]
        assert (r["delta"], r["ci_low"], r["ci_high"]) == pytest.approx((ref["delta"], ref["ci_low"], ref["ci_high"]),
                                                                         rel=1e-9)
        assert r["delta_pct"] == pytest.approx(100 * r["delta"] / alpha["views"]["all|correct"]["metrics"]["fde_cm"])
        for scene in scenes:
            ref = full["groups"][scene]["metrics"]["fde_cm"]
            r = alpha["reliance"][scene][cond]
            assert (r["delta"], r["ci_low"], r["ci_high"]) == pytest.approx(
                (ref["delta"], ref["ci_low"], ref["ci_high"]), rel=1e-9, abs=1e-12), (scene, cond)
            assert r["value"] == pytest.approx(alpha["views"][f"{scene}|{cond}"]["metrics"]["fde_cm"], rel=1e-9)
        assert len({round(alpha["reliance"][s][cond]["delta"], 9) for s in board.data["scopes"]}) > 1  # can fail


def test_numbers_are_those_of_score(lb_built: tuple[Any, Path], lb_submissions: Path, tiny_gt: Path) -> None:
    board, _ = lb_built
    summaries = score([lb_submissions / "alpha"], gt_dir=tiny_gt)
    alpha = entry(board, "alpha")
    for scope, s in summaries.items():
        for cond in s["conditions"]:
            v = alpha["views"][f"{scope}|{cond}"]
            assert v["metrics"] == s["per_condition"][cond]["metrics"]
            assert v["std"] == s["per_condition"][cond]["metrics_std"]
    assert alpha["seeds"] == sorted(SEEDS)
    gt = load_gt(tiny_gt)
    assert np.asarray(alpha["horizon"]["correct"]).shape == (gt.horizon, 3)
    assert alpha["horizon"]["correct"][-1][0] == pytest.approx(summaries["all"]["metrics"]["fde_cm"], rel=1e-5)


def test_phase_views_are_those_of_the_phase_report(lb_built: tuple[Any, Path], lb_submissions: Path,
                                                   tiny_gt: Path) -> None:
    from spvtp_bench.analysis.report import score_with_phases

    board, _ = lb_built
    _, report = score_with_phases([lb_submissions / "alpha"], gt_dir=tiny_gt)
    assert report is not None
    alpha = entry(board, "alpha")
    for scope in board.data["scopes"]:
        block = report["five_phase"]["scopes"][scope]["swap"]["transport"]
        assert alpha["phases"]["phase/transport"][f"{scope}|swap"] == {"metrics": block["metrics"],
                                                                       "std": block["metrics_std"]}
    block = report["pick_place"]["subsets"]["high_confidence"]["contact_window"]["correct"]["place"]
    assert alpha["phases"]["high_confidence/contact_window/place"]["all|correct"]["metrics"] == block["metrics"]
    assert [p["key"] for p in board.data["phases"]] == [k for k, _ in lb.PHASE_GROUPS]


def test_invalid_submission_is_listed_with_its_codes(lb_built: tuple[Any, Path]) -> None:
    board, site = lb_built
    (bad,) = board.data["invalid"]
    assert bad["folder"] == "broken"
    codes = [i["code"] for i in bad["issues"]]
    assert codes == ["invalid_card", "invalid_card", "missing_ids"]
    assert "authors" in bad["issues"][0]["message"] and "vision" in bad["issues"][1]["message"]
    assert "complete predictions only" in bad["issues"][2]["fix"]
    page = (site / "index.html").read_text()
    assert "[missing_ids]" in page and "Not ranked (1)" in page


def test_page_is_self_contained_and_escapes_user_text(lb_built: tuple[Any, Path]) -> None:
    _, site = lb_built
    page = (site / "index.html").read_text(encoding="utf-8")
    assert len(re.findall(r"<script", page)) == 2  # the embedded data and the table's code, nothing else
    assert "alert(" not in page.replace("alert(\\\"x\\\")", "").replace("alert(&quot;x&quot;)", "")
    assert "&lt;script&gt;alert(&quot;x&quot;)&lt;/script&gt; &amp; &quot;quotes&quot; &#x27;too&#x27;" in page
    assert "\\u003cscript\\u003e" in page and "plain &lt;b&gt;notes&lt;/b&gt;" in page
    assert 'href="https://example.org/m?a=1&amp;b=2"' in page
    assert not re.search(r'(src|<link[^>]*href)="(?!data:)', page) and "url(" not in page  # nothing is fetched
    assert "default-src 'none'" in page and "http://" not in page.split("<body>")[0]
    data = json.loads(page.split('id="lb-data">')[1].split("</script>")[0])
    assert any(e["model"] == SPECIAL_NAME for e in data["entries"])
    assert data == json.loads((site / "leaderboard.json").read_text())
    assert data["entries"][0]["figures"] and page.count("data:image/png;base64,") >= 4


def test_same_inputs_same_bytes_cold_and_warm(lb_submissions: Path, tiny_gt: Path, tmp_path: Path,
                                              lb_built: tuple[Any, Path]) -> None:
    _, site = lb_built
    board = lb.build_leaderboard(lb_submissions, gt_dir=tiny_gt, resamples=RESAMPLES, cache_dir=tmp_path / "cold")
    assert board.n_cached == 0
    lb.write_site(board, tmp_path / "cold-site")
    warm = lb.build_leaderboard(lb_submissions, gt_dir=tiny_gt, resamples=RESAMPLES, cache_dir=tmp_path / "cold",
                                build_time="2024-05-01 12:00 UTC")
    assert warm.n_cached == 5
    lb.write_site(warm, tmp_path / "warm-site")
    for name in ("index.html", "leaderboard.json"):
        assert (tmp_path / "cold-site" / name).read_bytes() == (site / name).read_bytes(), name
    warm_page = (tmp_path / "warm-site" / "index.html").read_text()
    assert "built 2024-05-01 12:00 UTC" in warm_page
    assert warm_page.replace(" · built 2024-05-01 12:00 UTC", "").replace('"built_at":"2024-05-01 12:00 UTC"',
                                                                       '"built_at":null') == \
        (site / "index.html").read_text()


def test_cache_rescoring_only_what_changed(lb_submissions: Path, tiny_gt: Path, tmp_path: Path) -> None:
    subs = tmp_path / "subs"
    shutil.copytree(lb_submissions, subs)
    cache = tmp_path / "cache"
    before = lb.build_leaderboard(subs, gt_dir=tiny_gt, resamples=RESAMPLES, cache_dir=cache, figures=False)
    gt = load_gt(tiny_gt)
    write_predictions(subs / "delta" / "seed0.parquet", gt.sample_ids, noisy(gt, 77, 0.001), gt.protocol_id, "delta",
                      seed=0, variant="bbox")
    board = lb.build_leaderboard(subs, gt_dir=tiny_gt, resamples=RESAMPLES, cache_dir=cache, figures=False)
    assert {c.name: c.cached for c in board.checks} == {"alpha": 1, "beta": 1, "broken": 1, "delta": 0, "gamma": 1}
    fde = [entry(b, "delta")["views"]["all|correct"]["metrics"]["fde_cm"] for b in (before, board)]
    assert fde[1] < 0.8 * fde[0]  # the new numbers


def test_primary_metric_option(lb_submissions: Path, tiny_gt: Path, tmp_path: Path) -> None:
    board = lb.build_leaderboard(lb_submissions, gt_dir=tiny_gt, metric="s10_pct", resamples=RESAMPLES,
                                 cache_dir=tmp_path / "c", figures=False)
    view = board.data["rankings"]["all|correct"]
    means = [next(e for e in board.data["entries"] if e["id"] == i)["views"]["all|correct"]["metrics"]["s10_pct"]
             for i in view["order"]]
    assert means == sorted(means, reverse=True) and board.data["higher_is_better"]
    assert "S@10" in board.data["ranking_rule"] and "higher is better" in board.data["ranking_rule"]


# ----------------------------------------------------------------------------------------------------------
# refusals of one submission


def _one(tmp_path: Path, gt_dir: Path, **kw: Any) -> lb.SubmissionCheck:
    gt = load_gt(gt_dir)
    write_submission(tmp_path / "sub", gt, "m", 0.02, 1, **kw)
    return tmp_path / "sub"  # type: ignore[return-value]


@pytest.mark.parametrize("mutate, code, text", [
    (lambda d: (d / "submission.json").unlink(), "missing_card", "no submission.json"),
    (lambda d: (d / "submission.json").write_text("{not json"), "invalid_card", "not valid JSON"),
    (lambda d: (d / "submission.json").write_text(json.dumps(card("m", link="javascript:alert(1)"))), "invalid_card",
     "link"),
    (lambda d: (d / "submission.json").write_text(json.dumps(card("m", autors="typo"))), "invalid_card", "autors"),
    (lambda d: (d / "submission.json").write_text(json.dumps(card("m", training_seeds=[1, 2]))), "seed_mismatch",
     "[0, 1, 42]"),
    (lambda d: (d / "submission.json").write_text(json.dumps(card("m", primary_variant="point"))), "unknown_variant",
     "point"),
    (lambda d: [f.unlink() for f in d.glob("*.parquet")], "no_predictions", "no predictions"),
    (lambda d: (d / "seed0.parquet").write_bytes(b"not parquet"), "not_parquet", "parquet"),
], ids=["no-card", "bad-json", "javascript-link", "unknown-field", "seeds", "unknown-variant", "no-files", "not-parquet"])
def test_refusals(tmp_path: Path, tiny_gt: Path, mutate: Any, code: str, text: str) -> None:
    d = _one(tmp_path, tiny_gt)
    mutate(d)
    chk = lb.check_submission(d, load_gt(tiny_gt), tmp_path / "cache")
    assert not chk.ok
    assert code in [i.code for i in chk.issues], chk.lines()
    assert any(text in i.line() for i in chk.issues if i.code == code), chk.lines()


def test_variants_need_a_primary_and_no_correct_is_refused(tmp_path: Path, tiny_gt: Path) -> None:
    gt = load_gt(tiny_gt)
    d = tmp_path / "sub"
    write_submission(d, gt, "m", 0.02, 1)
    write_predictions(d / "point" / "p.parquet", gt.sample_ids, noisy(gt, 3, 0.02), gt.protocol_id, "m", seed=42,
                      variant="point", condition="swap")
    chk = lb.check_submission(d, gt, tmp_path / "cache")
    assert [i.code for i in chk.issues] == ["ambiguous_variant"]
    (d / "submission.json").write_text(json.dumps(card("m", primary_variant="bbox")))
    chk = lb.check_submission(d, gt, tmp_path / "cache")
    assert chk.ok and chk.primary == "bbox" and set(chk.scores) == {"bbox", "point"}
    (d / "submission.json").write_text(json.dumps(card("m", primary_variant="point", training_seeds=[42])))
    chk = lb.check_submission(d, gt, tmp_path / "cache")
    assert [i.code for i in chk.issues] == ["no_correct_condition"]


def test_submit_check_command(lb_submissions: Path, tiny_gt: Path, tmp_path: Path) -> None:
    code, out = run("submit-check", str(lb_submissions / "broken"), "--gt", str(tiny_gt), "--cache-dir", str(tmp_path))
    assert code == 1
    assert "[invalid_card]" in out and "[missing_ids]" in out and "refused: 3 problem(s)" in out
    code, out = run("submit-check", str(lb_submissions / "alpha"), "--gt", str(tiny_gt), "--cache-dir", str(tmp_path))
    assert code == 0, out
    assert "accepted" in out and "variant bbox (ranked): 3 file(s), scored" in out and "FDE" in out
    code, out = run("submit-check", str(lb_submissions / "alpha"), "--cache-dir", str(tmp_path), "--json")  # registered gt
    assert code == 0 and json.loads(out)["ok"] is True


def test_leaderboard_command(lb_submissions: Path, tiny_gt: Path, tmp_path: Path) -> None:
    code, out = run("leaderboard", str(lb_submissions), "--gt", str(tiny_gt), "--out", str(tmp_path / "site"),
                    "--cache-dir", str(tmp_path / "c"), "--resamples", "1000", "--no-figures")
    assert code == 0, out
    assert "4 ranked, 1 not ranked" in out and "broken: 3 problem(s)" in out
    page = (tmp_path / "site" / "index.html").read_text()
    assert "built " in page and "Figures not available" in page
    assert page.count("<section class=\"detail\"") == 4


@pytest.mark.parametrize("args, message", [
    (["/nonexistent/subs"], "submissions folder not found"),
    (["{subs}", "--metric", "fde"], "did you mean 'fde_cm'"),
    (["{subs}", "--resamples", "10"], "--resamples 10 is below the minimum"),
], ids=["missing-folder", "unknown-metric", "few-resamples"])
def test_leaderboard_user_errors(lb_submissions: Path, tiny_gt: Path, tmp_path: Path, args: list[str],
                                 message: str) -> None:
    code, out = run("leaderboard", *[a.format(subs=lb_submissions) for a in args], "--gt", str(tiny_gt),
                    "--out", str(tmp_path / "site"), "--cache-dir", str(tmp_path / "c"))
    assert code == 2 and message in out and "Traceback" not in out
    assert len([ln for ln in out.splitlines() if ln.startswith("error:")]) == 1


def test_empty_submissions_folder(tmp_path: Path, tiny_gt: Path) -> None:
    (tmp_path / "subs").mkdir()
    code, out = run("leaderboard", str(tmp_path / "subs"), "--gt", str(tiny_gt), "--out", str(tmp_path / "site"))
    assert code == 2 and "holds no submission folders" in out


def test_embed_json_cannot_close_the_script() -> None:
    text = lb.embed_json({"m": "</script><script>alert(1)</script>", "a": "x & y", "u": "\u2028"})
    assert "<" not in text and ">" not in text and "&" not in text and "\u2028" not in text
    assert json.loads(text) == {"m": "</script><script>alert(1)</script>", "a": "x & y", "u": "\u2028"}


def test_pairs_cover_every_combination(lb_built: tuple[Any, Path]) -> None:
    board, _ = lb_built
    view = board.data["rankings"]["scene1|correct"]
    got = {(p["a"], p["b"]) for p in view["pairs"]}
    assert got == set(itertools.combinations(view["order"], 2))
