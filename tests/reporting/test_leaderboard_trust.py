"""A hostile or damaged submission or cache entry changes nothing but its own row (issue 15, sections 2, 6 and 8):
one-pass rendering, card text, quoting, self-verifying cache entries, relative paths, links, the order of
``submit-check``'s checks, ``SOURCE_DATE_EPOCH``, identical duplicate files."""

from __future__ import annotations

import copy
import json
import re
import shutil
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import pyarrow.parquet as pq
import pytest
from click.testing import CliRunner

from spvtp_bench.cli import main
from spvtp_bench.errors import ConfigError, OutputError, SubmissionError
from spvtp_bench.reporting import leaderboard as lb
from spvtp_bench.submission import load_gt, write_predictions
from tests.reporting.fake_submissions import SPECIAL_NAME, card, noisy


def run(*args: str, env: dict[str, str] | None = None) -> tuple[int, str]:
    r = CliRunner().invoke(main, list(args), env=env)
    return r.exit_code, r.output


def one_file(d: Path, gt: Any, model: str = "m", seed: int = 0, noise_seed: int = 1, name: str | None = None,
             **card_extra: Any) -> Path:
    """A cheap submission: its card and one predictions file (one seed, the correct prompt)."""
    d.mkdir(parents=True, exist_ok=True)
    (d / "submission.json").write_text(json.dumps(card(model, training_seeds=[seed], **card_extra)))
    return write_predictions(d / (name or f"seed{seed}.parquet"), gt.sample_ids, noisy(gt, noise_seed, 0.02),
                             gt.protocol_id, model, seed=seed, variant="bbox")


def page_data(page: str) -> Any:
    return json.loads(page.split('id="lb-data">')[1].split("</script>")[0])


# ----------------------------------------------------------------------------------------------------------
# the page: one pass, escaping


def test_slot_names_in_user_text_cannot_break_the_page(lb_built: tuple[Any, Path]) -> None:
    """A model named ``@@DETAILS@@`` (or notes holding ``/*JS*/``) once made the embedded JSON invalid."""
    board, _ = lb_built
    data = copy.deepcopy(board.data)
    data["entries"][0]["model"] = "@@DETAILS@@ @@DATA@@ /*JS*/"
    data["entries"][0]["card"]["notes"] = "@@INVALID@@ /*CSS*/ @@FOOTER@@"
    data["entries"][1]["card"]["authors"] = "@@RULE@@ @@SUMMARY@@"
    page = lb.render_page(data)
    assert page_data(page) == json.loads(lb.embed_json(lb.public_data(data)))
    assert page.count('<section id="details">') == 1 and page.count("window.spvtpLeaderboard") == 1
    assert page.count("How ranks are decided") == 1 and page.count('<footer id="footer">') == 1
    assert "<h3>@@DETAILS@@ @@DATA@@ /*JS*/</h3>" in page


def test_fill_template_is_one_pass() -> None:
    assert lb.fill_template("a @@X@@ b /*JS*/", {"X": "@@X@@ /*JS*/", "JS": "@@X@@"}) == "a @@X@@ /*JS*/ b @@X@@"


def test_refused_model_name_is_escaped_in_not_ranked(lb_built: tuple[Any, Path]) -> None:
    """Planted bug: the model name of a refused submission written into "Not ranked" without escaping."""
    board, _ = lb_built
    data = copy.deepcopy(board.data)
    data["invalid"][0]["model"] = SPECIAL_NAME
    data["invalid"][0]["folder"] = "<b>folder</b>"
    page = lb.render_page(data)
    section = page.split('<section id="invalid">')[1].split("</section>")[0]
    assert "<strong>&lt;script&gt;alert(&quot;x&quot;)&lt;/script&gt; &amp; &quot;quotes&quot; &#x27;too&#x27;</strong>" \
        in section
    assert "(folder &lt;b&gt;folder&lt;/b&gt;)" in section
    assert "<script" not in section and '<script>alert("x")' not in page


# ----------------------------------------------------------------------------------------------------------
# the card: control characters, huge values


@pytest.mark.parametrize("field, value", [
    ("model", "bad\x00name"), ("model", "two\nlines"), ("authors", "a\u2028b"), ("notes", "ring \x07 bell"),
    ("link", "https://example.org/\x1b[31m"), ("authors", "bidi \u202e override"),
], ids=["nul", "newline", "line-separator", "bell-in-notes", "escape-in-link", "bidi"])
def test_control_characters_in_card_fields_are_refused(tmp_path: Path, field: str, value: str) -> None:
    (tmp_path / "submission.json").write_text(json.dumps({**card("m"), field: value}))
    _, issues = lb.read_card(tmp_path)
    mine = [i for i in issues if i.code == "invalid_card" and i.message.startswith(f"{field}: holds control")]
    assert mine, [i.line() for i in issues]
    assert all(c not in i.line() for i in mine for c in "\x00\n\u2028\x07\x1b\u202e")


def test_notes_may_hold_line_breaks(tmp_path: Path) -> None:
    (tmp_path / "submission.json").write_text(json.dumps(card("m", notes="line one\n\tline two")))
    card_, issues = lb.read_card(tmp_path)
    assert issues == [] and card_ is not None


def test_huge_values_are_quoted_not_repeated(tmp_path: Path, tiny_gt: Path) -> None:
    """A 10 MB notes field once made a 21 MB page and a 10 MB submit-check line."""
    gt = load_gt(tiny_gt)
    d = tmp_path / "subs" / "huge"
    one_file(d, gt, notes="n" * 600_000, primary_variant="v" * 50_000)
    c = json.loads((d / "submission.json").read_text())
    c["model"] = "M" * 200_000
    c["x" * 100_000] = 1
    (d / "submission.json").write_text(json.dumps(c))
    code, out = run("submit-check", str(d), "--gt", str(tiny_gt), "--cache-dir", str(tmp_path / "cache"))
    assert code == 1 and out.count("[invalid_card]") >= 3 and "[unknown_variant]" in out, out[:3000]
    assert "more characters" in out
    assert max(len(line) for line in out.splitlines()) < 2000 and len(out) < 20_000
    big = tmp_path / "subs" / "ten-mb"
    one_file(big, gt, notes="n" * 10_000_000)
    code, out = run("submit-check", str(big), "--gt", str(tiny_gt), "--cache-dir", str(tmp_path / "cache"))
    assert code == 1 and "submission.json is 10,000," in out and len(out) < 5_000, out[:3000]
    board = lb.build_leaderboard(tmp_path / "subs", gt_dir=tiny_gt, resamples=1000, cache_dir=tmp_path / "cache",
                                 figures=False)
    lb.write_site(board, tmp_path / "site")
    assert (tmp_path / "site" / "index.html").stat().st_size < 200_000
    assert {s["model"] for s in board.data["invalid"]} == {"huge", "ten-mb"}  # an invalid name is not shown


# ----------------------------------------------------------------------------------------------------------
# the cache


def test_cache_key_changes_with_the_protocol_id(tmp_path: Path) -> None:
    """Planted bug: a cache key without the protocol id (same bundle hash, another protocol)."""
    f = tmp_path / "p.parquet"
    f.write_bytes(b"same bytes")
    a = SimpleNamespace(protocol_id="a" * 64, protocol={"gt_sha256": "h"})
    b = SimpleNamespace(protocol_id="b" * 64, protocol={"gt_sha256": "h"})
    assert lb.cache_key([f], a) == lb.cache_key([f], copy.deepcopy(a))  # type: ignore[arg-type]
    assert lb.cache_key([f], a) != lb.cache_key([f], b)  # type: ignore[arg-type]
    c = SimpleNamespace(protocol_id="a" * 64, protocol={"gt_sha256": "other"})
    assert lb.cache_key([f], a) != lb.cache_key([f], c)  # type: ignore[arg-type]


def _entry_dir(chk: lb.SubmissionCheck) -> Path:
    score = chk.primary_score
    assert score is not None
    return score.entry


def _set_fde(path: Path, value: Any) -> None:
    text = path.read_text()
    path.write_text(re.sub(r'"fde_cm": [0-9.eE+-]+', f'"fde_cm": {value}', text, count=1))


def _rehash(entry: Path) -> None:
    """What an attacker who knows the format does: recompute the entry's content hashes."""
    v = json.loads((entry / "entry.json").read_text())
    v["content"] = lb._entry_content(entry)
    (entry / "entry.json").write_text(json.dumps(v))


@pytest.mark.parametrize("damage, why", [
    (lambda e: _set_fde(e / "all" / "summary.json", 0.001), "all/summary.json changed"),
    (lambda e: _set_fde(e / "all" / "summary.json", "NaN"), "all/summary.json changed"),
    (lambda e: (e / "per_sample.parquet").write_bytes((e / "per_sample.parquet").read_bytes()[:300]),
     "per_sample.parquet changed"),
    (lambda e: next(p for p in e.iterdir() if p.name.startswith("scene")).joinpath("summary.json").unlink(),
     "summary.json is missing"),
    (lambda e: (e / "extra.json").write_text("{}"), "extra.json was added"),
    (lambda e: (e / "entry.json").write_text("{not json"), "Expecting property name"),
    (lambda e: (_set_fde(e / "all" / "summary.json", "NaN"), _rehash(e)), "could not be read"),
    (lambda e: ((e / "per_sample.parquet").write_bytes(b"PAR1 garbage PAR1"), _rehash(e)), "could not be read"),
], ids=["edited-metric", "nan", "truncated-per-sample", "missing-scene-summary", "added-file", "bad-verdict",
        "nan-rehashed", "corrupt-parquet-rehashed"])
def test_a_damaged_cache_entry_is_rescored_and_said_once(tmp_path: Path, tiny_gt: Path, damage: Any,
                                                         why: str) -> None:
    gt = load_gt(tiny_gt)
    d = tmp_path / "subs" / "m"
    one_file(d, gt)
    cache = tmp_path / "cache"
    first = lb.check_submission(d, gt, cache)
    assert first.ok and first.notes == []
    want = first.primary_score.summaries["all"]["metrics"]["fde_cm"]  # type: ignore[union-attr]
    damage(_entry_dir(first))
    again = lb.check_submission(d, gt, cache)
    assert again.ok and again.cached == 0, again.lines()
    assert len(again.notes) == 1 and why in again.notes[0] and "rescored" in again.notes[0], again.notes
    assert again.primary_score.summaries["all"]["metrics"]["fde_cm"] == want  # type: ignore[union-attr]
    third = lb.check_submission(d, gt, cache)
    assert third.ok and third.cached == 1 and third.notes == []  # said once


def test_edited_cache_cannot_change_the_ranking(tmp_path: Path, tiny_gt: Path) -> None:
    """Editing a cached summary once moved a submission from rank 2 to rank 1."""
    gt = load_gt(tiny_gt)
    subs = tmp_path / "subs"
    one_file(subs / "a-good", gt, "good", noise_seed=1)
    d = subs / "b-worse"
    d.mkdir(parents=True)
    (d / "submission.json").write_text(json.dumps(card("worse", training_seeds=[0])))
    write_predictions(d / "seed0.parquet", gt.sample_ids, noisy(gt, 2, 0.08), gt.protocol_id, "worse", seed=0,
                      variant="bbox")
    cache = tmp_path / "cache"
    before = lb.build_leaderboard(subs, gt_dir=tiny_gt, resamples=1000, cache_dir=cache, figures=False)
    order = before.data["rankings"]["all|correct"]["order"]
    worse = next(c for c in before.checks if c.name == "b-worse")
    _set_fde(_entry_dir(worse) / "all" / "summary.json", 0.0001)
    lines: list[str] = []
    after = lb.build_leaderboard(subs, gt_dir=tiny_gt, resamples=1000, cache_dir=cache, figures=False,
                                 progress=lines.append)
    assert after.data["rankings"]["all|correct"]["order"] == order
    assert after.data["entries"] == before.data["entries"]
    assert sum("was damaged" in ln for ln in lines) == 1, lines


# ----------------------------------------------------------------------------------------------------------
# paths, links


def test_refusal_lines_show_paths_relative_to_the_submissions_folder(tmp_path: Path, tiny_gt: Path,
                                                                      lb_submissions: Path) -> None:
    here = tmp_path / "one" / "subs"
    shutil.copytree(lb_submissions / "broken", here / "broken")
    cache = tmp_path / "cache"
    board = lb.build_leaderboard(here, gt_dir=tiny_gt, resamples=1000, cache_dir=cache, figures=False)
    files = sorted({i["file"] for i in board.data["invalid"][0]["issues"]})
    assert files == ["broken/p.parquet", "broken/submission.json"]
    there = tmp_path / "two" / "elsewhere"  # the same files elsewhere: the cached verdict names the new place
    shutil.copytree(here, there)
    again = lb.build_leaderboard(there, gt_dir=tiny_gt, resamples=1000, cache_dir=cache, figures=False)
    assert again.n_cached == 1
    lb.write_site(again, tmp_path / "site")
    for name in ("index.html", "leaderboard.json"):
        text = (tmp_path / "site" / name).read_text()
        assert str(tmp_path) not in text and "broken/p.parquet" in text, name
    code, out = run("submit-check", str(there / "broken"), "--gt", str(tiny_gt), "--cache-dir", str(cache))
    assert code == 1 and str(tmp_path) not in out and "broken/p.parquet: [missing_ids]" in out


def test_links_outside_the_submission_are_refused_and_not_read(tmp_path: Path, tiny_gt: Path) -> None:
    gt = load_gt(tiny_gt)
    d = tmp_path / "subs" / "m"
    one_file(d, gt)
    outside = tmp_path / "outside"
    one_file(outside, gt, "other", seed=0, noise_seed=9, name="stolen.parquet")
    (d / "stolen.parquet").symlink_to(outside / "stolen.parquet")
    (d / "more").symlink_to(outside, target_is_directory=True)
    (d / "inside.txt").symlink_to(d / "submission.json")  # a link inside the folder is fine
    chk = lb.inspect_submission(d)
    bad = sorted(i.file for i in chk.issues if i.code == "outside_link")
    assert bad == [str(d / "more"), str(d / "stolen.parquet")]
    assert [f.name for fs in chk.variants.values() for f in fs] == ["seed0.parquet"]
    card_link = tmp_path / "subs" / "c"
    card_link.mkdir()
    (card_link / "submission.json").symlink_to(outside / "submission.json")
    card_, issues = lb.read_card(card_link)
    assert card_ is None and [i.code for i in issues] == ["outside_link"]


# ----------------------------------------------------------------------------------------------------------
# submit-check: the folder before the protocol; SOURCE_DATE_EPOCH


def test_submit_check_reports_the_folder_before_asking_for_gt(tmp_path: Path, tiny_gt: Path) -> None:
    """Without --gt, an empty folder or a truncated file once got "pass --gt" instead of its real problem."""
    empty = tmp_path / "empty"
    empty.mkdir()
    code, out = run("submit-check", str(empty), "--cache-dir", str(tmp_path / "c"))
    assert code == 1 and "[missing_card]" in out and "[no_predictions]" in out and "Traceback" not in out, out
    gt = load_gt(tiny_gt)
    d = tmp_path / "subs" / "cut"
    f = one_file(d, gt)
    f.write_bytes(f.read_bytes()[:200])
    code, out = run("submit-check", str(d), "--cache-dir", str(tmp_path / "c"))
    assert code == 1 and "cut/seed0.parquet: [not_parquet]" in out and "error:" not in out, out
    (d / "submission.json").unlink()
    code, out = run("submit-check", str(d), "--cache-dir", str(tmp_path / "c"), "--json")
    assert code == 1 and {i["code"] for i in json.loads(out)["issues"]} == {"missing_card", "not_parquet"}


@pytest.mark.parametrize("value", ["99999999999999999999", "-5", "soon", "1e9"])
def test_source_date_epoch_out_of_range_is_one_line(tmp_path: Path, lb_submissions: Path, tiny_gt: Path,
                                                    value: str) -> None:
    code, out = run("leaderboard", str(lb_submissions), "--gt", str(tiny_gt), "--out", str(tmp_path / "site"),
                    env={"SOURCE_DATE_EPOCH": value})
    assert code == 2 and "Traceback" not in out, out
    (line,) = [ln for ln in out.splitlines() if ln.strip()]
    assert line.startswith("error:") and "SOURCE_DATE_EPOCH" in line


def test_source_date_epoch_fixes_the_build_time(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("SOURCE_DATE_EPOCH", "1714564800")
    assert lb.default_build_time() == "2024-05-01 12:00 UTC"
    monkeypatch.setenv("SOURCE_DATE_EPOCH", "x")
    with pytest.raises(ConfigError):
        lb.default_build_time()


# ----------------------------------------------------------------------------------------------------------
# identical duplicate files (interventions' correct.parquet beside predict's seed0.parquet)


def test_identical_duplicate_file_is_counted_once(tmp_path: Path, tiny_gt: Path) -> None:
    gt = load_gt(tiny_gt)
    subs = tmp_path / "subs"
    d = subs / "m"
    one_file(d, gt)
    order = np.random.default_rng(0).permutation(len(gt.sample_ids))  # the same rows, in another order
    (d / "interventions").mkdir()
    write_predictions(d / "interventions" / "correct.parquet", gt.sample_ids[order], noisy(gt, 1, 0.02)[order],
                      gt.protocol_id, "m", seed=0, condition="correct", variant="bbox")
    write_predictions(d / "interventions" / "swap.parquet", gt.sample_ids, noisy(gt, 5, 0.04), gt.protocol_id, "m",
                      seed=0, condition="swap", variant="bbox")
    chk = lb.check_submission(d, gt, tmp_path / "cache")
    assert chk.ok, chk.lines()
    assert chk.duplicates["bbox"] == {"seed0.parquet": "interventions/correct.parquet"}
    assert any("seed0.parquet holds exactly the rows of interventions/correct.parquet" in n for n in chk.notes)
    assert sorted(chk.primary_score.values) == ["correct", "swap"]  # type: ignore[union-attr]
    board = lb.build_leaderboard(subs, gt_dir=tiny_gt, resamples=1000, cache_dir=tmp_path / "cache", figures=False)
    (e,) = board.data["entries"]
    assert e["duplicates"] == {"seed0.parquet": "interventions/correct.parquet"}
    assert "seed0.parquet" not in e["files"]
    assert "counted once: seed0.parquet (the rows of interventions/correct.parquet)" in lb.render_page(board.data)


def test_overlapping_files_that_differ_name_both_files(tmp_path: Path, tiny_gt: Path) -> None:
    gt = load_gt(tiny_gt)
    d = tmp_path / "m"
    one_file(d, gt)
    (d / "interventions").mkdir()
    write_predictions(d / "interventions" / "correct.parquet", gt.sample_ids, noisy(gt, 2, 0.02), gt.protocol_id, "m",
                      seed=0, condition="correct", variant="bbox")
    chk = lb.check_submission(d, gt, tmp_path / "cache")
    (dup,) = [i for i in chk.issues if i.code == "duplicate_ids"]
    assert "interventions/correct.parquet and seed0.parquet all hold condition correct, seed 0" in dup.fix
    assert chk.duplicates["bbox"] == {}


def test_rows_digest_ignores_order_not_content(tmp_path: Path, tiny_gt: Path) -> None:
    gt = load_gt(tiny_gt)
    acts = noisy(gt, 1, 0.02)
    a = write_predictions(tmp_path / "a.parquet", gt.sample_ids, acts, gt.protocol_id, "m", seed=0)
    b = write_predictions(tmp_path / "b.parquet", gt.sample_ids[::-1], acts[::-1], gt.protocol_id, "m", seed=0)
    other = acts.copy()
    other[3, 5, 0] += 1e-3
    c = write_predictions(tmp_path / "c.parquet", gt.sample_ids, other, gt.protocol_id, "m", seed=0)
    d = write_predictions(tmp_path / "d.parquet", gt.sample_ids, acts, gt.protocol_id, "other-model", seed=0)
    e = write_predictions(tmp_path / "e.parquet", gt.sample_ids, acts, gt.protocol_id, "m", seed=1)
    assert lb.rows_digest(a) == lb.rows_digest(b)
    assert len({lb.rows_digest(p) for p in (a, c, d, e)}) == 4
    kept, dropped = lb.drop_identical_duplicates([a, b, c, d, e])
    assert kept == [a, c, d, e] and dropped == {b: a}
    assert pq.read_table(b).num_rows == len(gt.sample_ids)


# ----------------------------------------------------------------------------------------------------------
# figures left out


def test_figures_left_out_without_matplotlib_are_announced(tmp_path: Path, tiny_gt: Path, lb_submissions: Path,
                                                           monkeypatch: pytest.MonkeyPatch) -> None:
    from spvtp_bench.reporting import figures as plots

    monkeypatch.setattr(plots, "available", lambda: False)
    subs = tmp_path / "subs"
    shutil.copytree(lb_submissions / "broken", subs / "broken")
    code, out = run("leaderboard", str(subs), "--gt", str(tiny_gt), "--out", str(tmp_path / "site"),
                    "--cache-dir", str(tmp_path / "c"))
    assert code == 0, out
    assert out.count("figures left out: matplotlib is not installed") == 1 and "spvtp-bench[plots]" in out
    code, out = run("leaderboard", str(subs), "--gt", str(tiny_gt), "--out", str(tmp_path / "site"),
                    "--cache-dir", str(tmp_path / "c"), "--no-figures")
    assert code == 0 and "figures left out" not in out



# ----------------------------------------------------------------------------------------------------------
# the protocol is never chosen by the submissions (F5); outputs never land in inputs (F8)

OTHER_PROTOCOL = "0" * 64  # sorts before any real id: once won the tie of a 1-1 vote


def test_submissions_naming_several_protocols_refuse_the_build_without_gt(tmp_path: Path, tiny_gt: Path) -> None:
    """A hostile submission naming another protocol once decided (by a vote, ties by id) the bundle every
    legitimate submission was checked against; now the build is refused and asks for --gt."""
    gt = load_gt(tiny_gt)
    subs = tmp_path / "subs"
    one_file(subs / "good", gt)
    hostile = subs / "hostile"
    hostile.mkdir(parents=True)
    (hostile / "submission.json").write_text(json.dumps(card("h", training_seeds=[0])))
    write_predictions(hostile / "seed0.parquet", gt.sample_ids, noisy(gt, 2, 0.02), OTHER_PROTOCOL, "h", seed=0,
                      variant="bbox")
    with pytest.raises(SubmissionError, match="pass --gt GT_DIR"):
        lb.build_leaderboard(subs, resamples=1000, cache_dir=tmp_path / "cache", figures=False)
    code, out = run("leaderboard", str(subs), "--out", str(tmp_path / "site"), "--cache-dir", str(tmp_path / "cache"),
                    "--no-figures", "--resamples", "1000")
    assert code == 2 and "Traceback" not in out, out
    (line,) = [ln for ln in out.splitlines() if ln.strip()]
    assert line.startswith("error:") and "2 protocol ids" in line and "pass --gt GT_DIR" in line, line
    assert repr(OTHER_PROTOCOL) in line and repr(gt.protocol_id) in line
    assert not (tmp_path / "site").exists()
    # with --gt the hostile submission is refused alone and the good one ranked
    board = lb.build_leaderboard(subs, gt_dir=tiny_gt, resamples=1000, cache_dir=tmp_path / "cache", figures=False)
    assert [e["folder"] for e in board.data["entries"]] == ["good"]
    assert [c for i in board.data["invalid"] for c in [x["code"] for x in i["issues"]]] == ["protocol_mismatch"]
    # one protocol named: used as before
    shutil.rmtree(hostile)
    board = lb.build_leaderboard(subs, resamples=1000, cache_dir=tmp_path / "cache", figures=False)
    assert board.data["protocol_id"] == gt.protocol_id and len(board.data["entries"]) == 1


def test_many_protocol_ids_are_quoted_and_cut(tmp_path: Path, tiny_gt: Path) -> None:
    gt = load_gt(tiny_gt)
    subs = tmp_path / "subs"
    for k in range(6):
        d = subs / f"s{k}"
        d.mkdir(parents=True)
        write_predictions(d / "p.parquet", gt.sample_ids, noisy(gt, 1, 0.02), f"{k}" * 64 + "\n<x>", "m", seed=0)
    code, out = run("leaderboard", str(subs), "--out", str(tmp_path / "site"), "--cache-dir", str(tmp_path / "c"))
    (line,) = [ln for ln in out.splitlines() if ln.strip()]
    assert code == 2 and "6 protocol ids" in line and "and 3 more" in line and "pass --gt GT_DIR" in line, line
    assert line.count("<x>") == 3 and len(line) < 600


def test_submit_check_refuses_a_folder_naming_several_protocols(tmp_path: Path, tiny_gt: Path) -> None:
    gt = load_gt(tiny_gt)
    d = tmp_path / "subs" / "mixed"
    one_file(d, gt)
    write_predictions(d / "other.parquet", gt.sample_ids, noisy(gt, 2, 0.02), OTHER_PROTOCOL, "m", seed=0,
                      variant="bbox")
    code, out = run("submit-check", str(d), "--cache-dir", str(tmp_path / "c"))
    assert code == 2 and out.startswith("error:") and "2 protocol ids" in out and "pass --gt GT_DIR" in out, out
    code, out = run("submit-check", str(d), "--gt", str(tiny_gt), "--cache-dir", str(tmp_path / "c"))
    assert code == 1 and "mixed/other.parquet: [protocol_mismatch]" in out, out


def test_leaderboard_never_writes_into_its_inputs(tmp_path: Path, tiny_gt: Path, tiny_root: Path) -> None:
    gt = load_gt(tiny_gt)
    subs = tmp_path / "subs"
    one_file(subs / "zm", gt)
    before = sorted(p.relative_to(subs) for p in subs.rglob("*"))
    for out, msg in [(subs, "into the submissions folder"), (subs / "zm", "into the submissions folder"),
                     (subs / "new" / "site", "into the submissions folder"),
                     (tiny_gt / "site", "a ground-truth bundle"), (tiny_root / "site", "an EgoSPT data root")]:
        code, text = run("leaderboard", str(subs), "--gt", str(tiny_gt), "--out", str(out),
                         "--cache-dir", str(tmp_path / "cache"), "--no-figures", "--resamples", "1000")
        assert code == 2 and text.startswith("error:") and msg in text and len(text.splitlines()) == 1, (out, text)
        assert not (tmp_path / "cache").exists()  # refused before anything is scored
    assert sorted(p.relative_to(subs) for p in subs.rglob("*")) == before
    assert not (tiny_gt / "site").exists() and not (tiny_root / "site").exists()
    board = lb.build_leaderboard(subs, gt_dir=tiny_gt, resamples=1000, cache_dir=tmp_path / "cache", figures=False)
    with pytest.raises(OutputError, match="submissions folder"):
        lb.write_site(board, subs / "zm")
    assert not (subs / "zm" / "index.html").exists()
    page, _ = lb.write_site(board, tmp_path / "site")
    assert page.is_file()


def test_plot_never_writes_into_a_bundle_or_a_data_root(tmp_path: Path, tiny_gt: Path, tiny_root: Path) -> None:
    pytest.importorskip("matplotlib")
    gt = load_gt(tiny_gt)
    f = one_file(tmp_path / "m", gt)
    for args in (["horizon", str(f), "--gt", str(tiny_gt)], ["phases", str(tiny_gt)]):
        for out, kind in [(tiny_gt / "figs", "a ground-truth bundle"), (tiny_root / "figs", "an EgoSPT data root"),
                          (tiny_gt, "a ground-truth bundle")]:
            code, text = run("plot", *args, "--out", str(out))
            assert code == 2 and text.startswith("error:") and kind in text and len(text.splitlines()) == 1, text
    assert not (tiny_gt / "figs").exists() and not (tiny_root / "figs").exists()
    assert not list(tiny_gt.glob("*.png")) and not list(tiny_gt.glob("*.pdf"))
    from spvtp_bench.reporting import figures

    with pytest.raises(OutputError, match="ground-truth bundle"):
        figures.save_figure(object(), tiny_gt / "figs", "x")


@pytest.mark.parametrize("value", [" 12", "12 ", "\t12", "+12", "\u0663", "1\u0663", "\uff11\uff12", "12\n", " "])
def test_source_date_epoch_takes_ascii_digits_only(monkeypatch: pytest.MonkeyPatch, value: str) -> None:
    """``int()`` once accepted a space around the number and other scripts' digits (Arabic-Indic 3)."""
    monkeypatch.setenv("SOURCE_DATE_EPOCH", value)
    with pytest.raises(ConfigError, match="SOURCE_DATE_EPOCH"):
        lb.default_build_time()


def test_source_date_epoch_with_a_space_is_one_line_on_the_cli(tmp_path: Path, lb_submissions: Path,
                                                                tiny_gt: Path) -> None:
    code, out = run("leaderboard", str(lb_submissions), "--gt", str(tiny_gt), "--out", str(tmp_path / "site"),
                    env={"SOURCE_DATE_EPOCH": " 12"})
    (line,) = [ln for ln in out.splitlines() if ln.strip()]
    assert code == 2 and line.startswith("error:") and "ASCII digits" in line and "' 12'" in line, line


# ----------------------------------------------------------------------------------------------------------
# tables/report: the model name of a summary is one short line (L5)


@pytest.mark.parametrize("model, msg", [("M" * 100_000, "model is 100,000 characters long (at most 200)"),
                                        ("a\x1b[2Jb", "model holds a control character (U+001B)"),
                                        ("line\nbreak", "model holds a control character (U+000A)")])
def test_a_summary_model_name_too_long_or_with_control_characters_is_refused(tmp_path: Path, model: str,
                                                                             msg: str) -> None:
    from tests.reporting.paper_fakes import fake_score_folder

    folder = fake_score_folder(tmp_path / "eval", "vision_bbox_and_bbox", seeds=(0,), per_sample=False)[0]
    f = folder / "all" / "summary.json"
    doc = json.loads(f.read_text())
    doc["model"] = model
    f.write_text(json.dumps(doc))
    for args in (["tables", "--table", "baseline-results", "--row", f"mine={folder}"],
                 ["tables", "--table", "baseline-results", "--row", f"mine={f}"],
                 ["report", "--results", f"mine={folder}", "--resamples", "1000", "--out", str(tmp_path / "r")]):
        code, out = run(*args)
        assert code == 2 and out.startswith("error:") and msg in out and "summary.json" in out, (args, out[:500])
        assert len(out.strip().splitlines()) == 1 and len(out) < 500
    assert not (tmp_path / "r").exists()
    doc["model"] = "M" * 200
    f.write_text(json.dumps(doc))
    code, out = run("tables", "--table", "baseline-results", "--row", f"mine={folder}")
    assert code == 0, out[:500]
