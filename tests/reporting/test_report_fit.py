"""`report` (and `tables` without --table): a results folder goes only into the tables it fits, captions carry no
local path and no label or reference of the paper, and the report says when figures are left out."""

from __future__ import annotations

import csv
import re
from pathlib import Path

import pytest
from click.testing import CliRunner

from spvtp_bench.cli import main
from spvtp_bench.reporting.paper.render import build_table, make_tables, render
from spvtp_bench.reporting.paper.results import load_results
from spvtp_bench.reporting.paper.rows import fit_reason
from spvtp_bench.reporting.paper.tables import TABLE_LABELS, load_paper_table
from tests.reporting.paper_fakes import fake_score_folder

IV = {"correct": 0.0, "shuffle-object": 1.0, "shuffle-target": 2.0, "swap": 3.0}


def run(*args: str) -> tuple[int, str]:
    r = CliRunner().invoke(main, list(args))
    return r.exit_code, r.output


def write_horizon(folder: Path, h: int = 16) -> None:
    """An ``all/horizon.csv`` as `score` writes it: the correct prompt's mean per future step."""
    with (folder / "all" / "horizon.csv").open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["condition", "group", "seed", "stat", "h", "pos_l2_cm", "rot_geo_deg", "grip_l1_mm", "n_steps",
                    "segmenter", "protocol_id"])
        for k in range(1, h + 1):
            w.writerow(["correct", "all", "", "mean", k, 0.5 * k, 0.2 * k, 1.0, 10, "x", "f" * 64])


@pytest.fixture(scope="module")
def eval_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path, _ = fake_score_folder(tmp_path_factory.mktemp("fit") / "eval-mine", "vision_bbox_and_bbox", IV)
    write_horizon(path)
    return path


def test_results_fit_only_the_tables_that_compare_what_they_record(eval_dir: Path, tmp_path: Path) -> None:
    res = load_results(f"mine={eval_dir}")
    fits = {label for label in TABLE_LABELS if fit_reason(load_paper_table(label), res) is None}
    assert fits == {"external-baselines", "baseline-results", "prompt-interventions", "phase-analysis",
                    "pick-place-analysis", "pick-place-high-confidence", "baseline-confidence-intervals",
                    "additional-prompt-metrics"}  # prompt-noise: none of its conditions
    why = fit_reason(load_paper_table("ablation-vision-encoder-type"), res)
    assert why is not None and "compares encoder" in why
    assert fit_reason(load_paper_table("ablation-vision-encoder-type"), load_results(f"SAM-Base={eval_dir}")) is None
    correct_only, _ = fake_score_folder(tmp_path / "c", "none", seeds=(0,), per_sample=False)
    why = fit_reason(load_paper_table("prompt-interventions"), load_results(f"mine={correct_only}"))
    assert why is not None and "holds none of them" in why


def test_report_adds_the_row_only_where_it_fits(eval_dir: Path, tmp_path: Path) -> None:
    code, out = run("report", "--results", f"mine={eval_dir}", "--resamples", "1000", "--out", str(tmp_path / "r"))
    assert code == 0, out
    tex = {p.stem for p in (tmp_path / "r" / "tables").glob("*.tex")}
    assert tex == {"external-baselines", "baseline-results", "prompt-interventions", "additional-prompt-metrics"}
    text = (tmp_path / "r" / "report.md").read_text()
    assert "`ablation-vision-encoder-type`: mine: not added: the table compares encoder" in text
    assert "`vla-instance-id-diagnostic`: mine: not added: the table compares instruction" in text
    for label in tex:  # the user's tables are not the paper's: no \label or \ref of the paper, no local path
        latex = (tmp_path / "r" / "tables" / f"{label}.tex").read_text()
        caption = next(line for line in latex.splitlines() if "\\caption{" in line)
        assert str(tmp_path) not in caption and "eval-mine" not in caption, label
        assert "\\ref{" not in caption and "\\cite{" not in caption, label
        assert f"\\label{{tab:spvtp-{label}}}" in latex and f"\\label{{tab:{label}}}" not in latex
        assert "Rows added by spvtp-bench" in caption and "mine (results given, protocol ffffffffffff)" in caption
    assert "the paper's Table baseline-confidence-intervals" in (
        tmp_path / "r" / "tables" / "baseline-results.tex").read_text()


def test_tables_without_table_choose_the_fitting_tables_but_an_explicit_table_takes_the_row(eval_dir: Path) -> None:
    labels = [v.label for v in make_tables(rows=[f"mine={eval_dir}"])]
    assert "ablation-vision-encoder-type" not in labels and "baseline-results" in labels
    (view,) = make_tables(["ablation-vision-encoder-type"], rows=[f"mine={eval_dir}"])
    assert view.added


def test_the_papers_own_table_keeps_its_caption_and_label() -> None:
    latex = render(build_table(load_paper_table("pick-place-high-confidence")), "latex")
    assert "\\label{tab:pick-place-high-confidence}" in latex and "Table~\\ref{tab:pick-place-analysis}" in latex


def test_report_draws_the_horizon_figure(eval_dir: Path, tmp_path: Path) -> None:
    pytest.importorskip("matplotlib")
    code, out = run("report", "--results", f"mine={eval_dir}", "--resamples", "1000", "--out", str(tmp_path / "r"))
    assert code == 0, out
    assert (tmp_path / "r" / "figures" / "horizon.png").is_file() and "1 figure in" in out
    assert "![error against future step h, correct prompt](figures/horizon.png)" in (
        tmp_path / "r" / "report.md").read_text()


def test_report_says_when_figures_are_left_out_without_matplotlib(eval_dir: Path, tmp_path: Path,
                                                                  monkeypatch: pytest.MonkeyPatch) -> None:
    from spvtp_bench.reporting import figures as plots

    monkeypatch.setattr(plots, "available", lambda: False)
    code, out = run("report", "--results", f"mine={eval_dir}", "--resamples", "1000", "--out", str(tmp_path / "r"))
    assert code == 0, out
    msg = 'figures left out: matplotlib is not installed (install the plots extra: pip install "spvtp-bench[plots]")'
    assert msg in out and "0 figures in" in out
    text = (tmp_path / "r" / "report.md").read_text()
    assert re.search(r"## Figures\n\n- figures left out: matplotlib is not installed", text)
    assert not (tmp_path / "r" / "figures").exists()


def test_report_says_there_is_nothing_to_draw(tmp_path: Path) -> None:
    path, _ = fake_score_folder(tmp_path / "e", "none", seeds=(0,), per_sample=False)
    code, out = run("report", "--results", f"mine={path}", "--resamples", "1000", "--out", str(tmp_path / "r"))
    assert code == 0 and "no figures: none of the results has all/horizon.csv" in out
