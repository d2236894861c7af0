"""The paper's tables as data (reference_results/paper/) and `spvtp-bench tables`.

The data files are a transcription of the paper; ``test_every_table_reproduces_the_papers_latex`` renders each
back to LaTeX and compares it with the paper's own LaTeX kept beside it (``<label>.tex``), and
``test_tex_files_are_the_papers_text`` checks that file against the paper's source when the checkout has it.
"""

from __future__ import annotations

import copy
import csv
import io
import json
import re
from pathlib import Path

import jsonschema
import pytest
from click.testing import CliRunner

from spvtp_bench.cli import main
from spvtp_bench.data.layout import load_schema
from spvtp_bench.errors import ConfigError
from spvtp_bench.reporting.paper.render import build_table, make_tables, part_latex, render
from spvtp_bench.reporting.paper.results import load_results, reference_dir
from spvtp_bench.reporting.paper.tables import (
    PAPER_DIR,
    TABLE_LABELS,
    bold_mismatches,
    load_paper_table,
    normalize_latex,
    paper_latex,
    table_from_dict,
)
from tests.reporting.paper_fakes import SCENES, expected_metric, fake_score_folder

PAPER_SOURCE = Path(__file__).resolve().parents[2].parent / "shared" / "reference" / "spvtp-paper.tex"


def run(*args: str) -> tuple[int, str]:
    r = CliRunner().invoke(main, list(args))
    return r.exit_code, r.output


def tabulars(text: str) -> list[str]:
    return re.findall(r"\\begin\{tabular\}.*?\\end\{tabular\}", text, re.S)


def doc(label: str) -> dict:
    return json.loads((PAPER_DIR / f"{label}.json").read_text())


# ----------------------------------------------------------------------------------------------------------
# the transcription


@pytest.mark.parametrize("label", TABLE_LABELS, ids=TABLE_LABELS)
def test_every_table_reproduces_the_papers_latex(label: str) -> None:
    """Cell for cell: value, std, interval, decimals, bold, row labels, groups and header, as the paper prints."""
    view = build_table(load_paper_table(label))
    papers = tabulars(paper_latex(label))
    assert len(papers) == len(view.parts) >= 1
    for part, paper in zip(view.parts, papers):
        assert normalize_latex(part_latex(part)) == normalize_latex(paper), part.name


def test_the_full_latex_output_holds_every_table_unchanged() -> None:
    out = "".join(render(build_table(load_paper_table(label)), "latex") for label in TABLE_LABELS)
    for label in TABLE_LABELS:
        assert f"\\label{{tab:{label}}}" in out
        assert f"\\caption{{{doc(label)['caption']}}}" in out  # the caption is the paper's, nothing added
    assert normalize_latex("\n".join(tabulars(out))) == normalize_latex(
        "\n".join(t for label in TABLE_LABELS for t in tabulars(paper_latex(label))))


@pytest.mark.skipif(not PAPER_SOURCE.is_file(), reason="the paper's source (../shared/reference) is not checked out")
def test_tex_files_are_the_papers_text() -> None:
    """Each <label>.tex is the paper's tabulars of that table, character for character."""
    paper = PAPER_SOURCE.read_text(encoding="utf-8")
    for label in TABLE_LABELS:
        start = paper.index(f"\\label{{tab:{label}}}")
        end = min(i for i in (paper.find("\\end{table", start), paper.find("\\end{minipage}", start)) if i > 0)
        assert tabulars(paper_latex(label)) == tabulars(paper[start:end]), label


def test_data_files_follow_the_schema_and_name_every_table() -> None:
    validator = jsonschema.Draft202012Validator(load_schema("paper-table.schema.json"))
    assert sorted(p.stem for p in PAPER_DIR.glob("*.json")) == sorted(TABLE_LABELS)
    assert sorted(p.stem for p in PAPER_DIR.glob("*.tex")) == sorted(TABLE_LABELS)
    for label in TABLE_LABELS:
        d = doc(label)
        validator.validate(d)
        assert d["label"] == label and d["latex_label"] == f"tab:{label}"


@pytest.mark.parametrize("change", ["value", "decimals", "bold", "std", "row"], ids=str)
def test_a_changed_cell_no_longer_matches_the_paper(change: str) -> None:
    """The transcription test can fail: any change to a printed cell shows up."""
    d = copy.deepcopy(doc("external-baselines"))
    row = d["parts"][0]["groups"][0]["rows"][1]
    n = row["cells"][2][0]
    if change == "value":
        n["value"] += 0.01
    elif change == "decimals":
        for r in d["parts"][0]["groups"][0]["rows"]:
            r["cells"][2][0]["decimals"] = 3
        d["parts"][0]["columns"][2]["decimals"] = [3]
    elif change == "bold":
        n["bold"] = True
    elif change == "std":
        n["std"] = 0.5
    else:
        row["latex"] = "SmolVLA"
    part = build_table(table_from_dict(d)).parts[0]
    assert normalize_latex(part_latex(part)) != normalize_latex(tabulars(paper_latex("external-baselines"))[0])


def test_normalize_latex_removes_layout_only() -> None:
    a = "a &  $1.00\\!\\pm\\!0.10$ \\\\\n   & {9.42} & x \\\\"
    assert normalize_latex(a) == normalize_latex("a & $1.00\\!\\pm\\!0.10$ \\\\ & 9.42 & x \\\\")
    assert normalize_latex(a) != normalize_latex(a.replace("9.42", "9.24"))
    assert normalize_latex("\\multirow{3}{*}{All} & x \\\\") != normalize_latex("\\multirow3*All & x \\\\")


def test_malformed_table_data_is_one_clear_error() -> None:
    d = copy.deepcopy(doc("baseline-results"))
    d["parts"][0]["groups"][0]["rows"][0]["cells"].pop()
    with pytest.raises(ConfigError, match="6 cells for 7 columns"):
        table_from_dict(d, where="x.json")
    d = copy.deepcopy(doc("baseline-results"))
    d["parts"][0]["columns"][0]["metrics"] = ["pos_l3_cm"]
    with pytest.raises(ConfigError, match="not a valid paper table"):
        table_from_dict(d)
    with pytest.raises(ConfigError, match="did you mean 'baseline-results'"):
        load_paper_table("baseline-result")


def test_bold_mismatches_find_the_papers_two_slips() -> None:
    """Bold marks the best of its column in every table but two cells of two tables (the paper's own slips)."""
    found = {label: bold_mismatches(load_paper_table(label)) for label in TABLE_LABELS}
    assert {k for k, v in found.items() if v} == {"pick-place-analysis", "additional-prompt-metrics"}
    assert any("Target only" in m and "3.9" in m for m in found["pick-place-analysis"])
    assert any("BBox + visual, FDE" in m and "11.47" in m for m in found["additional-prompt-metrics"])


# ----------------------------------------------------------------------------------------------------------
# new rows


@pytest.fixture(scope="module")
def fakes(tmp_path_factory: pytest.TempPathFactory) -> dict:
    base = tmp_path_factory.mktemp("fake-score")
    conds = {"correct": 0.0, "shuffle-object": 1.0, "shuffle-target": 2.0, "swap": 3.0, "jitter-0.02": 0.2,
             "jitter-0.05": 0.5}
    mine = fake_score_folder(base / "mine", "vision_bbox_and_bbox", conds, seed=1)
    other = fake_score_folder(base / "other", "none", {"correct": 4.0}, seed=2)
    single = fake_score_folder(base / "single", "none", {"correct": -8.0}, seeds=(0,), seed=3)
    foreign = fake_score_folder(base / "foreign", "none", protocol_id="e" * 64, seed=4)
    return {"mine": mine, "other": other, "single": single, "foreign": foreign, "base": base}


def cells_of(view, row: str, part: int = 0) -> list:
    for g in view.parts[part].groups:
        for r in g.rows:
            if r.name == row:
                return list(r.cells)
    raise AssertionError(f"no row {row}")


def test_a_new_row_is_mean_and_std_over_seeds_in_the_papers_rounding(fakes: dict) -> None:
    path, df = fakes["mine"]
    view = build_table(load_paper_table("baseline-results"), results=[load_results(f"mine={path}")])
    cells = cells_of(view, "mine")
    for (col, metric), cell in zip([("Pos", "pos_l2_cm"), ("FDE", "fde_cm"), ("Rot", "rot_geo_deg"),
                                    ("Grip", "grip_l1_mm"), ("S2", "s2_pct"), ("S5", "s5_pct"),
                                    ("S10", "s10_pct")], cells):
        mean, std = expected_metric(df, "correct", metric)
        assert cell[0].value == pytest.approx(mean, rel=1e-12), col
        assert cell[0].std == pytest.approx(std, rel=1e-12), col
    md = render(view, "markdown")
    mean, std = expected_metric(df, "correct", "fde_cm")
    mine_line = next(line for line in md.splitlines() if line.startswith("| mine |"))
    assert f" {mean:.2f} ± {std:.2f}" in mine_line or f"**{mean:.2f} ± {std:.2f}**" in mine_line  # bold: the best
    latex = render(view, "latex")
    pos = expected_metric(df, "correct", "pos_l2_cm")[0]
    assert f"mine & ${pos:.2f}\\!\\pm\\!" in latex or f"mine & $\\mathbf{{{pos:.2f}\\!\\pm\\!" in latex
    assert "mine: results: score output" in md and "protocol ffffffffffff" in md


def test_per_scene_part_and_scene_groups_use_the_scene_summaries(fakes: dict) -> None:
    path, df = fakes["mine"]
    res = load_results(f"mine={path}")
    view = build_table(load_paper_table("external-baselines"), results=[res])
    per_scene = cells_of(view, "mine", part=1)
    for k, scene in enumerate(SCENES):
        mean, std = expected_metric(df, "correct", "fde_cm", scene)
        assert per_scene[3 * k + 1][0].value == pytest.approx(mean) and per_scene[3 * k + 1][0].std == pytest.approx(std)
    view = build_table(load_paper_table("ablation-vision-encoder-type"), results=[res])
    groups = {g.name: g for g in view.parts[0].groups}
    assert list(groups) == ["All", "Scene 1", "Scene 2", "Scene 3"]
    for k, scene in enumerate(SCENES):
        row = [r for r in groups[f"Scene {k + 1}"].rows if r.name == "mine"][0]
        assert row.cells[0][0].value == pytest.approx(expected_metric(df, "correct", "fde_cm", scene)[0])
        assert row.cells[0][0].std is None  # single-value table: the mean only


def test_condition_tables_get_a_row_per_condition_and_the_change_in_fde(fakes: dict) -> None:
    path, df = fakes["mine"]
    res = load_results(f"mine={path}")
    view = build_table(load_paper_table("prompt-noise"), results=[res])
    names = [r.name for g in view.parts[0].groups for r in g.rows if r.origin == "mine"]
    assert names == ["mine", "mine, jitter 2%", "mine, jitter 5%"]  # the conditions it has, in the table's order
    assert any("no rows for conditions jitter-0.10" in n for n in view.notes)
    base = expected_metric(df, "correct", "fde_cm")[0]
    j5 = expected_metric(df, "jitter-0.05", "fde_cm")[0]
    cells = cells_of(view, "mine, jitter 5%")
    assert cells[0][0].value == pytest.approx(j5) and cells[0][0].decimals == 4
    assert cells[1][0].value == pytest.approx(100 * (j5 / base - 1))
    assert cells_of(view, "mine")[1] == (None,)  # the reference row prints --
    view = build_table(load_paper_table("prompt-interventions"), results=[res])
    assert [r.name for r in view.parts[0].groups[0].rows[-4:]] == [
        "mine, shuffled object", "mine, shuffled target", "mine, role swap", "mine"]


def test_the_papers_bold_stays_and_added_rows_are_bolded_among_themselves(fakes: dict) -> None:
    """Added rows are not comparable with the paper's: a far better added row takes no bold from the paper's
    rows, and the added rows' bold is the best among them."""
    paper = build_table(load_paper_table("prompt-interventions"))
    printed = {r.name: [[n.bold for n in cell if n is not None] for cell in r.cells]
               for r in paper.parts[0].groups[0].rows}
    res = load_results(f"single={fakes['single'][0]}")  # offset -8: far better than every paper row
    view = build_table(load_paper_table("prompt-interventions"), results=[res])
    rows = {r.name: r for r in view.parts[0].groups[0].rows}
    assert rows["single"].cells[0][0].bold and rows["Correct BBox + visual"].cells[0][0].bold  # both bests
    for name, bolds in printed.items():
        assert [[n.bold for n in cell if n is not None] for cell in rows[name].cells] == bolds, name
    added = [r for r in rows.values() if r.name not in printed]
    for j in range(len(added[0].cells)):  # each column: the best added value (lower is better here) is bold
        vals = [(r.cells[j][0].value, r.cells[j][0].bold) for r in added if r.cells[j] and r.cells[j][0] is not None]
        if vals and all(v is not None for v, _ in vals):
            assert any(b for _, b in vals)
    assert not bold_mismatches(view.table)  # the data itself is untouched
    t = load_paper_table("pick-place-analysis")
    assert build_table(t).parts[0].groups[1].rows[1].cells[3][0].bold  # printed 3.9 stays bold without new rows


def test_rows_from_two_protocols_are_refused_unless_mixed(fakes: dict) -> None:
    a, b = load_results(f"mine={fakes['mine'][0]}"), load_results(f"foreign={fakes['foreign'][0]}")
    with pytest.raises(ConfigError, match="rows from different protocols"):
        build_table(load_paper_table("baseline-results"), results=[a, b])
    view = build_table(load_paper_table("baseline-results"), results=[a, b], allow_mixed_protocols=True)
    assert {r.origin for g in view.parts[0].groups for r in g.rows} == {"paper", "mine", "foreign"}
    assert "not the paper's runs" in view.caption


def test_reference_rows_come_from_reference_results_and_say_they_are_synthetic() -> None:
    folder = reference_dir("tiny")
    views = make_tables(["baseline-results", "phase-analysis"], reference="tiny")
    view = views[0]
    ref_rows = [r for g in view.parts[0].groups for r in g.rows if r.origin == "reference synthetic-tiny"]
    mc = json.loads((folder / "mean-chunk.json").read_text())
    row = [r for r in ref_rows if r.name == "mean-chunk"][0]
    assert row.cells[1][0].value == pytest.approx(mc["metrics"]["fde_cm"]) and row.protocol_id == mc["protocol_id"]
    assert "synthetic EgoSPT" in view.caption and "not comparable" in view.caption
    if (folder / "spot").is_dir():
        assert any(r.name.startswith("SPOT (") for r in ref_rows)
    else:
        assert any("SPOT reference rows: not available yet" in n for n in view.notes)
    assert not views[1].added and any("no phases/summary.json" in n for n in views[1].notes)


def test_a_phase_table_says_when_its_input_does_not_exist(fakes: dict) -> None:
    view = build_table(load_paper_table("phase-analysis"), results=[load_results(f"mine={fakes['mine'][0]}")])
    assert not view.added and any("no phases/summary.json" in n for n in view.notes)
    view = build_table(load_paper_table("baseline-confidence-intervals"),
                       results=[load_results(f"mine={fakes['mine'][0]}")])
    assert any("needs a `spvtp-bench compare --out` report" in n for n in view.notes)


# ----------------------------------------------------------------------------------------------------------
# end to end on the tiny protocol: score -> tables, compare -> tables


@pytest.fixture(scope="module")
def tiny_eval(tiny_gt: Path, tmp_path_factory: pytest.TempPathFactory) -> dict:
    """Two prompt variants of a noisy model, three seeds, correct and shuffled-target, scored with every output."""
    from spvtp_bench.reporting.paper.results import score_into
    from spvtp_bench.submission import load_gt, write_predictions
    from tests.reporting.fake_submissions import noisy

    gt = load_gt(tiny_gt)
    base = tmp_path_factory.mktemp("tiny-tables")
    out = {}
    for variant, scale in (("vision_bbox_and_bbox", 0.01), ("none", 0.04)):
        pred = base / f"pred-{variant}"
        pred.mkdir()
        for s in (0, 1, 2):
            for k, cond in enumerate(("correct", "shuffle-target")):
                write_predictions(pred / f"{cond}-{s}.parquet", gt.sample_ids, noisy(gt, 10 * s + k, scale + 0.02 * k),
                                  gt.protocol_id, "noisy", seed=s, condition=cond, variant=variant)
        score_into(sorted(pred.glob("*.parquet")), base / f"eval-{variant}", tiny_gt)
        out[variant] = (pred, base / f"eval-{variant}")
    return out


def test_tables_cli_puts_a_scored_model_into_the_papers_table(tiny_eval: dict, tmp_path: Path) -> None:
    _, ev = tiny_eval["vision_bbox_and_bbox"]
    summary = json.loads((ev / "all" / "summary.json").read_text())
    code, out = run("tables", "--table", "baseline-results", "--row", f"mine={ev}", "--format", "markdown")
    assert code == 0, out
    m, sd = summary["metrics"]["fde_cm"], summary["metrics_std"]["fde_cm"]
    assert "| mine | " in out and f"{m:.2f} ± {sd:.2f}" in out and "| No prompt | 9.39 ± 0.26 |" in out
    assert summary["protocol_id"][:12] in out
    code, out = run("tables", "--row", f"mine={ev}", "--format", "csv", "--out", str(tmp_path / "t"))
    assert code == 0, out
    written = sorted(p.name for p in (tmp_path / "t").iterdir())
    assert "baseline-results.csv" in written and "external-baselines.per-scene.csv" in written
    assert "phase-analysis.csv" in written and "pick-place-analysis.csv" in written  # score wrote phases/
    rows = list(csv.DictReader(io.StringIO((tmp_path / "t" / "baseline-results.csv").read_text())))
    mine = [r for r in rows if r["row"] == "mine"][0]
    assert mine["FDE (cm)"] == f"{m:.2f}" and mine["FDE (cm) std"] == f"{sd:.2f}"
    assert mine["protocol_id"] == summary["protocol_id"] and rows[0]["origin"] == "paper"
    ph = json.loads((ev / "phases" / "summary.json").read_text())
    transport = ph["scopes"]["all"]["shuffle-target"]["transport"]["metrics"]["fde_cm"]
    prow = [r for r in csv.DictReader(io.StringIO((tmp_path / "t" / "phase-analysis.csv").read_text()))
            if r["row"] == "mine, shuffled target"][0]
    assert prow["Transport FDE (cm)"] == ("" if transport is None else f"{transport:.2f}")


def test_tables_cli_scores_a_predictions_folder_and_takes_a_compare_report(tiny_eval: dict, tiny_gt: Path,
                                                                        tmp_path: Path) -> None:
    pred_a, ev = tiny_eval["vision_bbox_and_bbox"]
    pred_b, _ = tiny_eval["none"]
    code, out = run("tables", "--table", "baseline-results", "--row", f"raw={pred_a}", "--gt", str(tiny_gt),
                    "--format", "latex")
    assert code == 0, out
    fde = json.loads((ev / "all" / "summary.json").read_text())["metrics"]["fde_cm"]
    assert "raw & " in out and "(scored here)" in out
    assert f"${fde:.2f}\\!\\pm\\!" in out or f"$\\mathbf{{{fde:.2f}\\!\\pm\\!" in out  # bold when the best
    code, out = run("compare", str(pred_a), str(pred_b), "--gt", str(tiny_gt), "--resamples", "1000",
                    "--allow-few-episodes", "--out", str(tmp_path / "c.json"))
    assert code == 0, out
    report = json.loads((tmp_path / "c.json").read_text())
    code, out = run("tables", "--table", "baseline-confidence-intervals", "--row", f"vs. none={tmp_path / 'c.json'}",
                    "--format", "latex")
    assert code == 0, out
    d = report["metrics"]["fde_cm"]
    cell = f"${d['delta']:+.4f}$ [${d['ci_low']:.4f},{d['ci_high']:.4f}$]"
    assert (f"\\textbf{{{cell}}}" if d["excludes_zero"] else cell) in out
    assert "fewer than the minimum" in out  # compare's warning travels with the row


def test_tables_cli_user_errors_are_one_line(tmp_path: Path, fakes: dict) -> None:
    for args, msg in ((["--table", "nope"], "unknown table 'nope'"),
                      (["--row", f"x={tmp_path / 'missing'}"], "results not found"),
                      (["--row", f"x={tmp_path}"], "neither a score output folder"),
                      (["--no-paper"], "nothing to show"),
                      (["--row", f"a={fakes['mine'][0]}", "--row", f"b={fakes['foreign'][0]}"],
                       "rows from different protocols"),
                      (["--row", f"a={fakes['mine'][0]}", "--row", f"a={fakes['other'][0]}"], "share a name"),
                      (["--table", "baseline-results", "--reference", "small", "--mix-protocols", "--row",
                        f"zero-motion={fakes['mine'][0]}"], "is named like a reference row")):
        code, out = run("tables", *args)
        assert code == 2 and out.startswith("error: ") and msg in out and "Traceback" not in out, (args, out)


def test_tables_cli_paper_prints_every_table(tmp_path: Path) -> None:
    code, out = run("tables", "--paper", "--format", "latex")
    assert code == 0
    assert all(f"\\label{{tab:{label}}}" in out for label in TABLE_LABELS)
    code, out = run("tables", "--paper", "--format", "markdown", "--out", str(tmp_path / "md"))
    assert code == 0 and len(list((tmp_path / "md").glob("*.md"))) == len(TABLE_LABELS)


def test_claims_read_real_score_outputs(tiny_eval: dict) -> None:
    """The paired intervals of `claims --results` come from score's own per_sample.parquet."""
    _, a = tiny_eval["vision_bbox_and_bbox"]
    _, b = tiny_eval["none"]
    code, out = run("claims", "--results", str(a), "--results", str(b), "--claim", "pb-bbv-lowers-pos-fde",
                    "--claim", "ph-bbv-late", "--resamples", "1000", "--format", "json")
    assert code == 0, out
    rows = {r["id"]: r for r in json.loads(out)["claims"]}
    fde = [json.loads((p / "all" / "summary.json").read_text())["metrics"]["fde_cm"] for p in (a, b)]
    iv = rows["pb-bbv-lowers-pos-fde"]["intervals"][1]
    assert iv["delta"] == pytest.approx(fde[0] - fde[1], abs=1e-9) and iv["n_episodes"] == 6
    assert rows["pb-bbv-lowers-pos-fde"]["verdict"] == "not enough data"  # six episodes: below the minimum of ten
    assert rows["ph-bbv-late"]["verdict"] != "inputs missing"  # score wrote phases/
