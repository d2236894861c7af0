"""`tables`, `claims` and `report` on hostile or damaged inputs: one clear line for an impossible summary, names
refused or shown harmlessly, nothing a name carries becomes live LaTeX or Markdown."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest
from click.testing import CliRunner

from spvtp_bench.cli import main
from spvtp_bench.errors import ConfigError, SubmissionError
from spvtp_bench.reporting.paper.render import build_table, latex_to_text, render
from spvtp_bench.reporting.paper.results import Results, load_results
from spvtp_bench.reporting.paper.tables import load_paper_table, md_escape
from tests.reporting.paper_fakes import fake_score_folder

INJECTION = "zz\n\\input{/etc/passwd}\n%"
ONE_LINE_INJECTION = "zz \\input{/etc/passwd} %"


def run(*args: str) -> tuple[int, str]:
    r = CliRunner().invoke(main, list(args))
    return r.exit_code, r.output


def edit(folder: Path, change, scope: str = "all") -> None:
    """Apply ``change(doc)`` to ``folder/<scope>/summary.json`` (a plain text write: NaN stays NaN)."""
    f = folder / scope / "summary.json"
    doc = json.loads(f.read_text())
    change(doc)
    f.write_text(json.dumps(doc))


@pytest.fixture()
def folder(tmp_path: Path) -> Path:
    return fake_score_folder(tmp_path / "eval", "vision_bbox_and_bbox", seeds=(0,), per_sample=False)[0]


def _set(path: list, value) -> object:
    def change(doc: dict) -> None:
        d = doc
        for k in path[:-1]:
            d = d[k]
        d[path[-1]] = value
    return change


BAD = {
    "string metric": (["per_condition", "correct", "metrics", "fde_cm"], "abc",
                      "'abc' is not of type 'number', 'null' (at per_condition/correct/metrics/fde_cm)"),
    "NaN metric": (["per_condition", "correct", "metrics", "fde_cm"], float("nan"), "fde_cm is nan"),
    "infinite metric": (["metrics", "pos_l2_cm"], float("inf"), "pos_l2_cm is inf"),
    "negative error": (["per_condition", "correct", "metrics", "fde_cm"], -1.5, "fde_cm is negative"),
    "rate above 100": (["per_condition", "correct", "metrics", "s10_pct"], 140.0, "outside [0, 100]"),
    "negative rate": (["per_condition", "correct", "metrics", "s2_pct"], -3.0, "s2_pct is negative"),
    "negative std": (["per_condition", "correct", "metrics_std", "fde_cm"], -0.2, "fde_cm is negative"),
    "coverage over one": (["coverage", "fraction"], 1.5, "coverage fraction 1.5 is outside [0, 1]"),
    "missing key": (["per_condition", "correct", "metrics"], {"fde_cm": 1.0}, "not a valid score summary"),
    "model not a string": (["model"], 12, "not a valid score summary: 12 is not of type 'string' (at model)"),
}


@pytest.mark.parametrize("case", list(BAD), ids=list(BAD))
def test_an_impossible_summary_is_one_line_in_every_command(folder: Path, tmp_path: Path, case: str) -> None:
    path, value, msg = BAD[case]
    edit(folder, _set(path, value))
    for args in (["tables", "--table", "baseline-results", "--row", f"mine={folder}"],
                 ["claims", "--results", f"mine={folder}", "--resamples", "1000"],
                 ["report", "--results", f"mine={folder}", "--resamples", "1000", "--out", str(tmp_path / "r")]):
        code, out = run(*args)
        assert code == 2 and out.startswith("error: ") and msg in out, (args, out)
        assert len(out.strip().splitlines()) == 1 and "Traceback" not in out
        assert "summary.json" in out
    assert not (tmp_path / "r").exists()


def test_a_damaged_scene_summary_is_refused_too(folder: Path) -> None:
    edit(folder, _set(["per_condition", "correct", "metrics", "fde_cm"], float("nan")), scope="scene2")
    with pytest.raises(SubmissionError, match=r"scene2/summary.json: fde_cm is nan"):
        load_results(f"mine={folder}")


def test_a_compare_report_with_nan_is_refused(tmp_path: Path) -> None:
    f = tmp_path / "c.json"
    f.write_text('{"difference": "A - B", "metrics": {"fde_cm": {"delta": NaN, "ci_low": 0, "ci_high": 1, '
                 '"excludes_zero": false}}}')
    code, out = run("tables", "--table", "baseline-confidence-intervals", "--row", f"x={f}")
    assert code == 2 and "fde_cm delta is nan, not a finite number" in out


@pytest.mark.parametrize(("name", "msg"), [("a\nb", "control character (U+000A)"), ("a\u202eb", "U+202E"),
                                           ("x" * 101, "101 characters long (at most 100)")],
                         ids=["newline", "bidi", "long"])
def test_row_names_with_control_characters_or_too_long_are_refused(folder: Path, name: str, msg: str) -> None:
    with pytest.raises(ConfigError, match=re.escape(msg)):
        load_results(f"{name}={folder}")
    code, out = run("tables", "--row", f"{name}={folder}")
    assert code == 2 and out.startswith("error: ") and msg in out and len(out.strip().splitlines()) == 1


def test_a_folder_name_with_a_newline_is_refused_as_a_name(tmp_path: Path) -> None:
    odd, _ = fake_score_folder(tmp_path / "a\nb", "none", seeds=(0,), per_sample=False)
    with pytest.raises(ConfigError, match="give it a short one-line name: NAME=PATH"):
        load_results(str(odd))
    assert load_results(f"ok={odd}").name == "ok"


def hostile(folder: Path) -> Results:
    """Results whose name and model carry LaTeX and Markdown (built as a library user could build them: a summary
    file with such a model name is refused by ``load_results``)."""
    res = load_results(f"mine={folder}")
    for doc in res.summaries.values():
        doc["model"] = INJECTION + " | **x** <script>alert(1)</script>"
    return Results(name="m_1 & **b** | <script>$x$ \\input{y} ~#%", path=INJECTION, kind="score",
                   summaries=res.summaries, scenes=res.scenes)


def live_latex_lines(text: str) -> list[str]:
    """The lines TeX would execute: not comments."""
    return [line for line in text.splitlines() if not line.lstrip().startswith("%")]


def test_latex_output_escapes_every_text_and_keeps_comments_on_one_line(folder: Path) -> None:
    view = build_table(load_paper_table("baseline-results"), results=[hostile(folder)])
    latex = render(view, "latex")
    assert "\\input{" not in "\n".join(live_latex_lines(latex))
    assert all(not line.startswith("\\input") for line in latex.splitlines())
    rows = [line for line in latex.splitlines() if line.startswith("% rows: ")]
    assert any("[U+000A]\\input{/etc/passwd}[U+000A]%" in line for line in rows)  # shown, on the comment's line
    row = next(line for line in latex.splitlines() if "m\\_1" in line and "\\\\" in line)
    assert row.lstrip().startswith(r"m\_1 \& **b** | <script>\$x\$ \textbackslash{}input\{y\} \textasciitilde{}\#\%")
    caption = next(line for line in latex.splitlines() if "\\caption{" in line)
    assert r"m\_1 \& **b**" in caption and "\\input{" not in caption


def test_report_tex_files_carry_no_live_input(folder: Path, tmp_path: Path) -> None:
    edit(folder, _set(["model"], INJECTION))  # a line break in a model name is refused at load
    code, out = run("report", "--results", f"mine={folder}", "--resamples", "1000", "--out", str(tmp_path / "r"))
    assert code == 2 and "model holds a control character (U+000A)" in out and not (tmp_path / "r").exists(), out
    edit(folder, _set(["model"], ONE_LINE_INJECTION))
    code, out = run("report", "--results", f"mine={folder}", "--resamples", "1000", "--out", str(tmp_path / "r"))
    assert code == 0, out
    texs = list((tmp_path / "r" / "tables").glob("*.tex"))
    assert texs
    for tex in texs:
        assert "\\input{" not in "\n".join(live_latex_lines(tex.read_text())), tex.name
    md = (tmp_path / "r" / "report.md").read_text()
    assert r"model zz \\input{/etc/passwd} %" in md  # visible and escaped


def test_markdown_output_escapes_cells_rows_and_caption(folder: Path) -> None:
    view = build_table(load_paper_table("baseline-results"), results=[hostile(folder)])
    md = render(view, "markdown")
    row = next(line for line in md.splitlines() if line.startswith("| m"))
    assert row.startswith(r"| m\_1 &amp; \*\*b\*\* \| &lt;script&gt;\$x\$ \\input{y} \~\#% | ")
    assert row.count(" | ") == 7  # eight cells: the name did not add one
    assert "<script>" not in md and "**x**" not in md and "\n\\input" not in md
    assert all(line.startswith(("|", "**Table", "Rows:", "- ", "Notes:")) or not line for line in md.splitlines())
    caption = md.splitlines()[0]
    assert "Rows added by spvtp-bench" in caption and r"m\_1 &amp; \*\*b\*\* \| &lt;script&gt;" in caption
    assert "textbackslash" not in caption


def test_md_escape_and_latex_to_text() -> None:
    assert md_escape("a&b%c_d|e\\f*g`h[i]j~k$l<m>\nn") == (
        "a&amp;b%c\\_d\\|e\\\\f\\*g\\`h\\[i\\]j\\~k\\$l&lt;m&gt;\\[U+000A\\]n")
    assert latex_to_text("mean $\\pm$ std, 95\\% CI, Table~\\ref{tab:prompt-noise}") == (
        "mean ± std, 95% CI, Table prompt-noise")


def test_no_table_claims_or_report_output_goes_into_a_ground_truth_bundle(folder: Path, tmp_path: Path) -> None:
    gt = tmp_path / "gt"
    gt.mkdir()
    (gt / "protocol.json").write_text("{}")
    (gt / "samples.parquet").write_bytes(b"")
    for args in (["tables", "--paper", "--table", "prompt-noise", "--out", str(gt / "t")],
                 ["claims", "--paper", "--out", str(gt / "c.md")],
                 ["report", "--results", f"mine={folder}", "--resamples", "1000", "--out", str(gt / "r")]):
        code, out = run(*args)
        assert code == 2 and "into a ground-truth bundle" in out, (args, out)
    assert sorted(p.name for p in gt.iterdir()) == ["protocol.json", "samples.parquet"]


def test_a_bracket_after_a_latex_row_end_and_a_hash_in_markdown_are_plain_text() -> None:
    """`\\\\[20cm]` would be a row's vertical space and `# h` a heading: both stay the text they are."""
    from spvtp_bench.reporting.paper.tables import _latex_escape

    assert _latex_escape("[20cm] x") == "{[}20cm{]} x"
    assert "\\\\" + _latex_escape("[20cm] x") != "\\\\[20cm] x"
    assert md_escape("# h") == "\\# h" and not md_escape("## h").startswith("#")
