"""The numbers the tables print: bold at the printed precision, the change in FDE against the correct prompt,
the decimals of each column, no signed zero, and the order in which `score` shows an interventions folder."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest
from click.testing import CliRunner

from spvtp_bench.cli import main
from spvtp_bench.reporting.paper.render import build_table, render
from spvtp_bench.reporting.paper.results import load_results
from spvtp_bench.reporting.paper.tables import fmt, load_paper_table
from spvtp_bench.reporting.text import compare_table, fmt_num, intervention_table, score_table
from tests.reporting.paper_fakes import fake_score_folder


def set_metric(folder: Path, condition: str, metric: str, value: float) -> None:
    """Put ``value`` as the mean of ``metric`` under ``condition`` in every scope's summary of ``folder``."""
    for f in folder.glob("*/summary.json"):
        doc = json.loads(f.read_text())
        doc["per_condition"][condition]["metrics"][metric] = value
        if doc["condition"] == condition:
            doc["metrics"][metric] = value
        f.write_text(json.dumps(doc))


def row(view, name: str):
    return next(r for g in view.parts[0].groups for r in g.rows if r.name == name)


def test_a_tie_after_rounding_bolds_both(tmp_path: Path) -> None:
    """5.004 and 4.996 both print as 5.00: both are the best FDE (planted bug: comparing unrounded values)."""
    a, _ = fake_score_folder(tmp_path / "a", "none", seeds=(0,), per_sample=False, seed=1)
    b, _ = fake_score_folder(tmp_path / "b", "none", seeds=(0,), per_sample=False, seed=2)
    set_metric(a, "correct", "fde_cm", 5.004)
    set_metric(b, "correct", "fde_cm", 4.996)
    view = build_table(load_paper_table("baseline-results"), results=[load_results(f"a={a}"),
                                                                      load_results(f"b={b}")])
    fa, fb = row(view, "a").cells[1][0], row(view, "b").cells[1][0]
    assert fa.text() == fb.text() == "5.00"
    assert fa.bold and fb.bold
    assert not row(view, "No prompt").cells[1][0].bold
    assert "| a | " in render(view, "markdown") and "**5.00**" in render(view, "markdown")


def test_baseline_results_bolds_the_best_added_row_and_leaves_the_papers_rows_alone(tmp_path: Path) -> None:
    """The paper prints baseline-results without bold; with new rows, the best new cell of each column is bold
    and the paper's rows stay as printed (not comparable with the new ones)."""
    assert not any(n is not None and n.bold for g in build_table(load_paper_table("baseline-results")).parts[0].groups
                   for r in g.rows for c in r.cells for n in c)
    a, _ = fake_score_folder(tmp_path / "a", "none", seeds=(0,), per_sample=False, seed=1)
    b, _ = fake_score_folder(tmp_path / "b", "none", seeds=(0,), per_sample=False, seed=2)
    set_metric(a, "correct", "fde_cm", 99.0)  # the worse FDE of the two
    set_metric(b, "correct", "fde_cm", 98.0)
    set_metric(a, "correct", "pos_l2_cm", 1.0)  # the better Pos. L2
    set_metric(b, "correct", "pos_l2_cm", 2.0)
    view = build_table(load_paper_table("baseline-results"), results=[load_results(f"a={a}"), load_results(f"b={b}")])
    assert not row(view, "a").cells[1][0].bold and row(view, "b").cells[1][0].bold  # 98 < 99, though both bad
    assert row(view, "a").cells[0][0].bold and not row(view, "b").cells[0][0].bold
    paper_rows = [r for g in view.parts[0].groups for r in g.rows if r.name not in ("a", "b")]
    assert paper_rows and not any(n is not None and n.bold for r in paper_rows for c in r.cells for n in c)
    latex = render(view, "latex")
    assert "\\mathbf{98.00}" in latex and "\\mathbf{1.00}" in latex and "\\mathbf{11.14" not in latex


def intervention_summary(fde: dict[str, float]) -> dict:
    metrics = {"rot_geo_deg": 10.0, "g_end_pct": 90.0, "combined5_pct": 20.0, "combined10_pct": 40.0}
    return {"per_condition": {c: {"metrics": {"fde_cm": v, **metrics}} for c, v in fde.items()}}


def test_intervention_table_divides_by_the_correct_fde_and_prints_four_decimals() -> None:
    """dFDE = 100 (FDE_condition / FDE_correct - 1): 15 against 10 is +50.00, not +33.33 (planted bug: dividing
    by the condition's FDE); FDE with the paper's 4 decimals (planted bug: 1 decimal)."""
    text = intervention_table(intervention_summary({"swap": 15.0, "correct": 10.0, "shuffle-object": 12.34567}))
    lines = {line.split()[0]: line.split() for line in text.splitlines()[2:]}
    assert lines["swap"][1:3] == ["15.0000", "+50.00"]
    assert lines["shuffle-object"][1:3] == ["12.3457", "+23.46"]
    assert lines["correct"][1:3] == ["10.0000", "--"]


def test_conditions_are_in_the_papers_order() -> None:
    text = intervention_table(intervention_summary({"missing-target": 13.0, "scale-0.9": 10.0, "swap": 15.0,
                                                    "jitter-0.05": 11.0, "correct": 10.0, "shuffle-target": 14.0,
                                                    "shuffle-object": 12.0}))
    assert [line.split()[0] for line in text.splitlines()[2:]] == [
        "correct", "shuffle-object", "shuffle-target", "swap", "jitter-0.05", "scale-0.9", "missing-target"]


def test_no_table_prints_a_signed_zero() -> None:
    assert fmt_num(-0.001, 2) == "0.00" and fmt_num(-0.001, 2, signed=True) == "+0.00"
    assert fmt_num(-0.006, 2) == "-0.01" and fmt(-0.00004, 4) == "0.0000"
    text = intervention_table(intervention_summary({"correct": 10.0, "swap": 9.9999999}))
    assert "-0.00" not in text and "+0.00" in text
    cmp = {"model_a": "a", "model_b": "b", "seeds": [0], "n_episodes": 12, "n_samples": 40, "resamples": 1000,
           "seed": 0, "metrics": {"fde_cm": {"delta": -0.00001, "ci_low": -0.00004, "ci_high": 0.00003,
                                             "excludes_zero": False}}}
    assert not re.search(r"-0\.0+(?!\d*[1-9])", compare_table(cmp))


def test_a_new_row_never_prints_a_signed_zero(tmp_path: Path) -> None:
    conds = {"correct": 0.0, "jitter-0.02": 0.0}
    a, _ = fake_score_folder(tmp_path / "a", "vision_bbox_and_bbox", conds, seeds=(0,), per_sample=False)
    set_metric(a, "correct", "fde_cm", 10.0)
    set_metric(a, "jitter-0.02", "fde_cm", 9.99999)  # -0.0001%: prints as a change of zero
    view = build_table(load_paper_table("prompt-noise"), results=[load_results(f"a={a}")])
    for fmt_name in ("latex", "markdown", "csv"):
        out = render(view, fmt_name)
        assert "+0.00" in out and "-0.00" not in out, fmt_name


def test_score_table_prints_fde_with_two_decimals(tmp_path: Path) -> None:
    a, _ = fake_score_folder(tmp_path / "a", "none", seeds=(0,), per_sample=False)
    set_metric(a, "correct", "fde_cm", 12.3456)
    summaries = {"all": json.loads((a / "all" / "summary.json").read_text())}
    body = score_table(summaries).splitlines()
    assert body[1].split()[4] == "FDE" and body[3].split()[3] == "12.35"  # header: Pos.L2 cm, FDE cm


@pytest.fixture(scope="module")
def interventions_folder(tiny_gt: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One seed of a noisy model under five prompt conditions, as `interventions` writes them (one file each)."""
    from spvtp_bench.submission import load_gt, write_predictions
    from tests.reporting.fake_submissions import noisy

    gt = load_gt(tiny_gt)
    d = tmp_path_factory.mktemp("iv") / "pred"
    d.mkdir()
    for k, cond in enumerate(("swap", "missing-object", "correct", "jitter-0.05", "shuffle-object")):
        write_predictions(d / f"{cond}.parquet", gt.sample_ids, noisy(gt, k, 0.02 + 0.01 * k), gt.protocol_id,
                          "noisy", seed=0, condition=cond, variant="vision_bbox_and_bbox")
    return d


def test_score_leads_an_interventions_folder_with_the_prompt_conditions_table(
        interventions_folder: Path, tiny_gt: Path, tmp_path: Path) -> None:
    r = CliRunner().invoke(main, ["score", str(interventions_folder), "--gt", str(tiny_gt), "--no-phases",
                                  "--out", str(tmp_path / "eval")])
    assert r.exit_code == 0, r.output
    lines = r.output.splitlines()
    short, long_ = lines.index("prompt conditions (all samples):"), lines.index("every condition and scope:")
    assert lines[0].startswith("model noisy") and short < long_
    order = ["correct", "shuffle-object", "swap", "jitter-0.05", "missing-object"]
    assert [line.split()[0] for line in lines[short + 3:short + 3 + len(order)]] == order
    firsts = [line.split()[0].split("/")[0] for line in lines[long_ + 3:] if "/" in line.split()[0]]
    assert list(dict.fromkeys(firsts)) == order
    summary = json.loads((tmp_path / "eval" / "all" / "summary.json").read_text())
    pc = summary["per_condition"]
    swap = next(line for line in lines[short:long_] if line.startswith("swap"))
    change = 100 * (pc["swap"]["metrics"]["fde_cm"] / pc["correct"]["metrics"]["fde_cm"] - 1)
    assert swap.split()[1:3] == [f"{pc['swap']['metrics']['fde_cm']:.4f}", fmt(change, 2, signed=True)]


def test_prompt_noise_change_is_against_the_correct_prompt(tmp_path: Path) -> None:
    conds = {"correct": 0.0, "jitter-0.20": 0.0}
    a, _ = fake_score_folder(tmp_path / "a", "vision_bbox_and_bbox", conds, seeds=(0,), per_sample=False)
    set_metric(a, "correct", "fde_cm", 10.0)
    set_metric(a, "jitter-0.20", "fde_cm", 15.0)
    view = build_table(load_paper_table("prompt-noise"), results=[load_results(f"a={a}")])
    cell = row(view, "a, jitter 20%").cells[1][0]
    assert cell.text(signed=True) == "+50.00"  # 15 / 10 - 1, not (15 - 10) / 15


def test_a_model_whose_seeds_agree_says_so_under_the_score_table(tiny_gt: Path, tmp_path: Path) -> None:
    """Three seeds of a deterministic model show ±0.00: the table says that is no measure of seed noise."""
    import numpy as np

    from spvtp_bench.scoring import score
    from spvtp_bench.submission import load_gt, write_predictions

    gt = load_gt(tiny_gt)
    acts = gt.actions.astype(np.float64)
    acts[..., :3] += 0.01
    files = [write_predictions(tmp_path / f"s{s}.parquet", gt.sample_ids, acts, gt.protocol_id, "det", seed=s)
             for s in (0, 1, 2)]
    text = score_table(score(files, gt_dir=tiny_gt))
    assert "the 3 seeds give the same values" in text
    noisy_acts = []
    for s in (0, 1):
        a = acts.copy()
        a[..., :3] += np.random.default_rng(s).normal(0, 0.01, a[..., :3].shape)
        noisy_acts.append(a)
    files = [write_predictions(tmp_path / f"n{s}.parquet", gt.sample_ids, a, gt.protocol_id, "n", seed=s)
             for s, a in zip((0, 1), noisy_acts)]
    assert "give the same values" not in score_table(score(files, gt_dir=tiny_gt))
