"""Attack round 3 (issue 25, section 1) on the leaderboard and ``submit-check``: a submission nested 100,000 levels
deep, a parameter count of 10^400, a submission folder that is a link to ``/``, a plain file among the
submissions and a cache folder inside a submission. Each refuses that one submission (or the command, in one
line) and the others are ranked."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pyarrow.parquet as pq
import pytest
from click.testing import CliRunner

from spvtp_bench.cli import main
from spvtp_bench.errors import OutputError
from spvtp_bench.reporting import leaderboard as lb
from spvtp_bench.reporting.leaderboard.site import _params
from spvtp_bench.submission import load_gt, write_predictions
from tests.reporting.fake_submissions import card, noisy

RESAMPLES = 1000


def one_file(d: Path, gt: Any, model: str, card_text: str | None = None) -> Path:
    """A cheap submission: its card (``card_text`` as written, else a valid one) and one predictions file."""
    d.mkdir(parents=True, exist_ok=True)
    (d / "submission.json").write_text(card_text if card_text is not None else json.dumps(card(model, training_seeds=[0])))
    return write_predictions(d / "seed0.parquet", gt.sample_ids, noisy(gt, 1, 0.02), gt.protocol_id, model, seed=0,
                             variant="bbox")


def deep_options(path: Path) -> None:
    """Rewrite a predictions file's ``spvtp.predictor_options`` as 4,900 nested lists (9,806 characters, under the
    10,000-character limit)."""
    table = pq.read_table(path)
    meta = dict(table.schema.metadata)
    meta[b"spvtp.predictor_options"] = ('{"a":' + "[" * 4900 + "]" * 4900 + "}").encode()
    pq.write_table(table.replace_schema_metadata(meta), path)


@pytest.fixture(scope="module")
def attacked(tiny_gt: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A submissions folder: one good submission beside every attack."""
    gt = load_gt(tiny_gt)
    root = tmp_path_factory.mktemp("attacks") / "subs"
    one_file(root / "good", gt, "good")
    deep_options(one_file(root / "deep-options", gt, "deep-options"))
    nested = json.dumps(card("deep-card", training_seeds=[0], notes="x")).replace('"x"', "[" * 100_000 + "]" * 100_000)
    one_file(root / "deep-card", gt, "deep-card", nested)
    huge = json.dumps(card("big-int", training_seeds=[0])).replace("1234567", "1" + "0" * 400)
    one_file(root / "big-int", gt, "big-int", huge)
    (root / "root-link").symlink_to("/")
    (root / "NOTES.txt").write_text("not a submission")
    return root


def test_each_attack_refuses_only_its_own_submission(attacked: Path, tiny_gt: Path, tmp_path: Path) -> None:
    """Once: a RecursionError (nested options or card) and an OverflowError (10^400 parameters) stopped the whole
    build, and the link to / was walked."""
    said: list[str] = []
    board = lb.build_leaderboard(attacked, gt_dir=tiny_gt, resamples=RESAMPLES, cache_dir=tmp_path / "cache",
                                 figures=False, progress=said.append)
    assert [e["folder"] for e in board.data["entries"]] == ["good"]
    refused = {i["folder"]: i["issues"] for i in board.data["invalid"]}
    assert sorted(refused) == ["big-int", "deep-card", "deep-options", "root-link"]
    assert [i["code"] for i in refused["deep-options"]] == ["bad_text"]
    assert "spvtp.predictor_options: lists and objects nested more than 32 levels deep" in \
        refused["deep-options"][0]["message"]
    assert [i["code"] for i in refused["deep-card"]] == ["invalid_card"]
    assert "nested more than 32 levels deep" in refused["deep-card"][0]["message"]
    assert [i["code"] for i in refused["big-int"]] == ["invalid_card"]
    assert "greater than the maximum of 1000000000000000" in refused["big-int"][0]["message"]
    assert len(refused["big-int"][0]["message"]) < 600  # the 401 digits are quoted, not repeated
    assert [i["code"] for i in refused["root-link"]] == ["linked_submission"]
    assert any(s == "skipped NOTES.txt: not a folder (each submission is a sub-folder)" for s in said)
    page, data = lb.write_site(board, tmp_path / "site")
    assert "linked_submission" in page.read_text() and data.is_file()


@pytest.mark.parametrize(("name", "code"), [("deep-options", "bad_text"), ("deep-card", "invalid_card"),
                                            ("big-int", "invalid_card")])
def test_submit_check_refuses_what_the_leaderboard_refuses(name: str, code: str, attacked: Path, tiny_gt: Path,
                                                          tmp_path: Path) -> None:
    r = CliRunner().invoke(main, ["submit-check", str(attacked / name), "--gt", str(tiny_gt), "--cache-dir",
                                  str(tmp_path / "cache")])
    assert r.exit_code == 1 and "Traceback" not in r.output, r.output
    assert f"[{code}]" in r.output and "refused: 1 problem(s)" in r.output


def test_the_cache_never_goes_into_a_submission_or_a_bundle(attacked: Path, tiny_gt: Path, tmp_path: Path) -> None:
    """``--cache-dir subs/good/cache`` once made submission good refused (its cache files became its files)."""
    before = sorted(str(p) for p in (attacked / "good").rglob("*"))
    for args in (["leaderboard", str(attacked), "--out", str(tmp_path / "site"), "--cache-dir",
                  str(attacked / "good" / "cache")],
                 ["submit-check", str(attacked / "good"), "--cache-dir", str(attacked / "good" / "c")],
                 ["leaderboard", str(attacked), "--out", str(tmp_path / "site"), "--cache-dir", str(tiny_gt / "c")]):
        r = CliRunner().invoke(main, [*args, "--gt", str(tiny_gt)])
        lines = r.output.strip().splitlines()
        assert r.exit_code == 2 and len(lines) == 1 and "Traceback" not in r.output, r.output
        assert "refusing to put the scoring cache into" in lines[0] and "--cache-dir" in lines[0]
    assert sorted(str(p) for p in (attacked / "good").rglob("*")) == before
    assert not (tmp_path / "site").exists() and not (tiny_gt / "c").exists()
    with pytest.raises(OutputError, match="the submissions folder"):
        lb.check_cache_dir(attacked, attacked)


def test_a_folder_of_links_only_is_one_line(tmp_path: Path, tiny_gt: Path) -> None:
    subs = tmp_path / "subs"
    subs.mkdir()
    (subs / "a").symlink_to("/")
    r = CliRunner().invoke(main, ["leaderboard", str(subs), "--gt", str(tiny_gt), "--out", str(tmp_path / "site")])
    assert r.exit_code == 2 and r.output.count("\n") == 1 and "only symbolic links" in r.output, r.output


def test_the_schema_bounds_numbers_and_both_copies_agree() -> None:
    root = Path(__file__).resolve().parents[2]
    packaged = json.loads((root / "spvtp_bench" / "schemas" / "submission.schema.json").read_text())
    assert packaged == json.loads((root / "protocols" / "submission.schema.json").read_text())
    props = packaged["properties"]
    assert props["parameters"]["maximum"] == 10**15
    assert props["training_seeds"]["items"]["maximum"] == 2**63 - 1


@pytest.mark.parametrize(("n", "shown"), [(123_000_000, "123.0M (123,000,000)"), (10**400, "not stated"),
                                          (True, "not stated"), (-5, "not stated"), (None, "not stated")])
def test_the_page_never_converts_an_unbounded_parameter_count(n: Any, shown: str) -> None:
    assert _params(n) == shown
