"""The paper's claims: recomputed from its own tables (`claims --paper`) and checked on results (`--results`)."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from spvtp_bench.cli import main
from spvtp_bench.errors import ConfigError
from spvtp_bench.reporting.paper import claims as cl
from spvtp_bench.reporting.paper.results import load_results
from spvtp_bench.stats.bootstrap import paired_bootstrap
from tests.reporting.paper_fakes import fake_score_folder

PAPER_SOURCE = Path(__file__).resolve().parents[2].parent / "shared" / "reference" / "spvtp-paper.tex"
#: the paper's sections whose prose discusses the tables and ablation figures
DISCUSSION = ("Experiments", "Comparison with External VLA Baselines", "Prompting Baselines",
              "Spatial Prompt Dependence and Robustness", "Role-Specific Effects Across Execution",
              "Architecture Ablations", "Qualitative Evaluation", "Conclusion", "Additional Information-Source Controls",
              "External VLA Input Diagnostics", "Pick/Place Boundary Analysis",
              "Statistical Details for Prompting Baselines", "Additional Prompt Analyses",
              "Additional Architecture Ablations", "Additional Ablation: Vision Encoder Size")


def run(*args: str) -> tuple[int, str]:
    r = CliRunner().invoke(main, list(args))
    return r.exit_code, r.output


@pytest.fixture(scope="module")
def paper() -> dict[str, dict]:
    return {r["id"]: r for r in cl.check_paper()}


# ----------------------------------------------------------------------------------------------------------
# --paper


@pytest.mark.parametrize(("cid", "expected"), [
    # the paper's own arithmetic, typed here from its tables
    ("pb-bbv-lowers-pos-fde", [9.39 - 6.90, 17.75 - 11.14]),
    ("ext-fde-margin-grows", [10.98 - 10.59, 17.48 - 10.88, 20.01 - 12.37]),
    ("ph-bbv-late", [100 * (1 - 12.29 / 15.63), 100 * (1 - 12.83 / 25.41)]),
    ("pn-jitter-dose-response", [100 * (x / 11.4655 - 1) for x in (11.6984, 12.3716, 14.2021, 17.5195)]),
    ("pi-shuffle-raises-fde", [100 * (13.8424 / 11.4655 - 1), 100 * (18.4667 / 11.4655 - 1)]),
    ("et-spread-grows", [14.18 - 10.83, 20.90 - 12.24]),
    ("es-large-scene3-gripper", [30.91 - 18.71]),
], ids=lambda x: x if isinstance(x, str) else "")
def test_claims_are_recomputed_from_the_tables(paper: dict, cid: str, expected: list[float]) -> None:
    got = paper[cid]["recomputed"]  # printed with one decimal more than the sentence
    assert got == [f"{e:.{len(g.split('.')[1])}f}" for g, e in zip(got, expected)]


def test_an_inconsistency_in_the_paper_is_a_row(paper: dict) -> None:
    """The shuffles raise FDE by 20.73%/61.06% by the paper's own table, not the 20.74%/61.04% it states."""
    r = paper["pi-shuffle-raises-fde"]
    assert r["agreement"] == cl.DISAGREES and r["per_value"] == [cl.DISAGREES, cl.DISAGREES]
    assert r["stated"] == ["20.74%", "61.04%"]
    assert paper["pi-swap-largest"]["agreement"] == cl.AGREES  # 92.60% does follow from the table
    assert paper["bold-pick-place-analysis"]["agreement"] == cl.DISAGREES
    assert "3.9" in paper["bold-pick-place-analysis"]["detail"]
    assert paper["et-spread-grows"]["agreement"] == cl.AGREES and paper["et-spread-grows"]["holds"] is False
    assert "8.82" in paper["et-spread-grows"]["detail"]  # Scene 2's spread is the largest
    assert paper["ext-scene-hierarchy"]["holds"] is False and "SPOT Pos." in paper["ext-scene-hierarchy"]["detail"]


def test_rounding_of_the_cells_is_allowed_for(paper: dict) -> None:
    """A bootstrap delta of -0.1683 against means printed as 7.07 and 6.90: only the cells' rounding separates them."""
    r = paper["cons-bootstrap-vs-target-only"]
    assert r["agreement"] == cl.WITHIN_ROUNDING
    assert r["per_value"][0] == cl.WITHIN_ROUNDING and r["per_value"][-1] == cl.AGREES  # 3.00 exactly
    assert paper["cons-dinov2-default"]["agreement"] == cl.WITHIN_ROUNDING  # 1.13 cm against 11.33 mm
    assert paper["cons-noise-delta-column"]["agreement"] == cl.AGREES


def test_every_claim_is_listed_and_figure_claims_have_no_table_data(paper: dict) -> None:
    ids = [c.id for c in cl.claims()]
    assert len(ids) == len(set(ids)) and list(paper) == ids
    figs = [r for r in paper.values() if r["figure"]]
    assert figs and all(r["agreement"] == cl.NO_TABLE for r in figs)
    assert "49.7%" in paper["fig-head-flow"]["stated"]
    agreements = {r["agreement"] for r in paper.values()}
    assert agreements <= {cl.AGREES, cl.WITHIN_ROUNDING, cl.DISAGREES, cl.NO_TABLE, cl.QUALITATIVE}
    qual = [r for r in paper.values() if r["agreement"] == cl.QUALITATIVE]
    assert qual and all(r["holds"] is not None for r in qual)


@pytest.mark.skipif(not PAPER_SOURCE.is_file(), reason="the paper's source (../shared/reference) is not checked out")
def test_every_number_in_the_papers_discussion_is_a_claim() -> None:
    """Each decimal number of the prose that discusses the tables and ablation figures is stated by some claim."""
    text = PAPER_SOURCE.read_text(encoding="utf-8")
    parts = re.split(r"(?m)^\\(?:sub)?section\{([^}]*)\}", text)
    body = "".join(c.split("\\bibliographystyle")[0] for name, c in zip(parts[1::2], parts[2::2])
                   if name in DISCUSSION)
    body = re.sub(r"\\begin\{(table\*?|figure\*?|minipage)\}.*?\\end\{\1\}", " ", body, flags=re.S)
    body = re.sub(r"(?m)^\s*%.*$", "", body)
    numbers = re.findall(r"(?<![\w.$])\d+\.\d+", body)
    assert len(numbers) > 50  # a guard that the section split still finds the prose
    stated = {f"{abs(s.value):.{s.decimals}f}" for c in cl.claims() if c.kind != "dataset" for s in c.stated}
    assert [n for n in numbers if n not in stated] == []
    for c in cl.claims():
        for s in c.stated:
            if c.kind == "sentence":
                assert f"{abs(s.value):.{s.decimals}f}" in body, c.id


def test_claims_paper_cli_formats(tmp_path: Path) -> None:
    code, out = run("claims", "--paper")
    assert code == 0 and "pi-shuffle-raises-fde  [prompt-interventions]  DISAGREES" in out
    assert re.search(r"\d+ claims: \d+ agrees", out)
    code, out = run("claims", "--paper", "--format", "json", "--claim", "pb-bbv-improves-s10")
    rows = json.loads(out)
    assert [r["id"] for r in rows] == ["pb-bbv-improves-s10"] and rows[0]["recomputed"] == ["13.950"]
    code, out = run("claims", "--paper", "--format", "markdown", "--out", str(tmp_path / "c.md"))
    assert code == 0 and (tmp_path / "c.md").read_text().startswith("| claim |")
    code, out = run("claims", "--paper", "--claim", "pb-bbv-improve-s10")
    assert code == 2 and "did you mean 'pb-bbv-improves-s10'" in out
    code, out = run("claims")
    assert code == 2 and "exactly one of --paper and --results" in out


# ----------------------------------------------------------------------------------------------------------
# --results


def folders(tmp_path: Path, offset: float, noise: float = 1.0, n_episodes: int = 24, seeds=(0, 1, 2)) -> dict:
    """No prompt at +offset (errors up, success down) against BBox + visual at 0, on the same samples."""
    bbv, dfb = fake_score_folder(tmp_path / "bbv", "vision_bbox_and_bbox", noise=noise, n_episodes=n_episodes,
                                 seeds=seeds, seed=1)
    none, dfn = fake_score_folder(tmp_path / "none", "none", {"correct": offset}, noise=noise, n_episodes=n_episodes,
                                  seeds=seeds, seed=1, own_seed=7)
    return {"bbv": (bbv, dfb), "none": (none, dfn)}


def check(paths: list[str], cid: str, resamples: int = 2000) -> dict:
    rows, _ = cl.check_results([load_results(p) for p in paths], [cid], resamples=resamples)
    return rows[0]


def test_a_clear_difference_is_reproduced_with_its_paired_interval(tmp_path: Path) -> None:
    f = folders(tmp_path, offset=3.0)
    r = check([str(f["bbv"][0]), str(f["none"][0])], "pb-bbv-lowers-pos-fde")
    assert r["verdict"] == cl.REPRODUCED, r
    iv = r["intervals"][1]  # FDE: BBox + visual minus No prompt
    dfb, dfn = f["bbv"][1], f["none"][1]
    a = np.stack([dfb[dfb.seed == s].sort_values("sample_id").fde_cm.to_numpy() for s in (0, 1, 2)])[..., None]
    b = np.stack([dfn[dfn.seed == s].sort_values("sample_id").fde_cm.to_numpy() for s in (0, 1, 2)])[..., None]
    ep = np.unique(dfb[dfb.seed == 0].sort_values("sample_id").episode_key, return_inverse=True)[1]
    ref = paired_bootstrap(a, b, ep, n_resamples=2000, seed=0)
    assert iv["delta"] == pytest.approx(dfb.fde_cm.mean() - dfn.fde_cm.mean(), abs=1e-9)
    assert (iv["ci_low"], iv["ci_high"]) == pytest.approx((ref.lo[0], ref.hi[0]))
    assert iv["ci_high"] < 0 and iv["n_episodes"] == 24


def test_the_verdicts(tmp_path: Path) -> None:
    rev = folders(tmp_path / "rev", offset=-3.0)
    assert check([str(rev["bbv"][0]), str(rev["none"][0])], "pb-bbv-lowers-pos-fde")["verdict"] == cl.NOT_REPRODUCED
    tiny = folders(tmp_path / "tiny", offset=0.2, noise=3.0)  # right direction, intervals that include zero
    r = check([str(tiny["bbv"][0]), str(tiny["none"][0])], "pb-bbv-lowers-pos-fde")
    assert r["verdict"] == cl.NOT_ENOUGH and "includes zero" in r["detail"]
    same = folders(tmp_path / "same", offset=0.0)
    r = check([str(same["bbv"][0]), str(same["none"][0])], "pb-s2-unchanged")
    assert r["verdict"] == cl.REPRODUCED and r["intervals"][0]["ci_low"] <= 0 <= r["intervals"][0]["ci_high"]
    few = folders(tmp_path / "few", offset=3.0, n_episodes=6)
    r = check([str(few["bbv"][0]), str(few["none"][0])], "pb-bbv-lowers-pos-fde")
    assert r["verdict"] == cl.NOT_ENOUGH and "fewer than 10" in r["detail"]
    r = check([str(rev["bbv"][0])], "pb-bbv-lowers-pos-fde")
    assert r["verdict"] == cl.MISSING and "results of prompt variant none" in r["detail"]
    one = folders(tmp_path / "one", offset=1.0, seeds=(0,))
    r = check([f"Visual={one['none'][0]}", str(one["bbv"][0])], "pb-bbv-stabler")
    assert r["verdict"] == cl.NOT_ENOUGH and "two or more seeds" in r["detail"]


def test_results_are_matched_by_name_before_variant(tmp_path: Path) -> None:
    """'No prompt=DIR' stands for that row whatever its variant; a figure role is matched by name only."""
    f = folders(tmp_path, offset=3.0)
    r = check([f"No prompt={f['bbv'][0]}", f"BBox + visual={f['none'][0]}"], "pb-bbv-lowers-pos-fde")
    assert r["verdict"] == cl.NOT_REPRODUCED  # the names swap the roles
    r = check([f"flow={f['bbv'][0]}", f"diffusion={f['none'][0]}"], "fig-head-flow")
    assert r["verdict"] == cl.REPRODUCED and len(r["intervals"]) == 4
    r = check([str(f["bbv"][0]), str(f["none"][0])], "fig-head-flow")
    assert r["verdict"] == cl.MISSING and "no results named 'flow'" in r["detail"]


def test_best_claims_use_the_rows_given(tmp_path: Path) -> None:
    """A "best" claim holds among the rows given; with rows missing it is only partly checked, never reproduced."""
    f = folders(tmp_path, offset=3.0)
    r = check([str(f["bbv"][0]), str(f["none"][0])], "pb-bbv-highest-s10")
    assert r["verdict"] == cl.PARTLY and "2 of 5 cells" in r["detail"]
    r = check([str(f["bbv"][0])], "pb-bbv-highest-s10")
    assert r["verdict"] == cl.MISSING


def test_condition_claims_read_one_folders_conditions(tmp_path: Path) -> None:
    conds = {"correct": 0.0, "shuffle-object": 1.0, "shuffle-target": 2.0, "swap": 3.0}
    path, _ = fake_score_folder(tmp_path / "iv", "vision_bbox_and_bbox", conds)
    r = check([str(path)], "pi-shuffle-raises-fde")
    assert r["verdict"] == cl.REPRODUCED and len(r["intervals"]) == 3
    path, _ = fake_score_folder(tmp_path / "iv2", "vision_bbox_and_bbox", {**conds, "shuffle-target": 0.5})
    assert check([str(path)], "pi-shuffle-raises-fde")["verdict"] == cl.NOT_REPRODUCED  # target below object


def test_a_condition_row_prefers_the_results_that_hold_its_condition(tmp_path: Path) -> None:
    """A model's correct-prompt folder over seeds and its interventions folder share a variant: the
    intervention claims read the one that has the conditions (its correct prompt too, so every interval is
    paired), the correct-prompt claims the first given."""
    seeds, _ = fake_score_folder(tmp_path / "seeds", "vision_bbox_and_bbox")
    conds = {"correct": 0.0, "shuffle-object": 1.0, "shuffle-target": 2.0, "swap": 3.0}
    iv, _ = fake_score_folder(tmp_path / "iv", "vision_bbox_and_bbox", conds, seeds=(42,))
    r = check([str(seeds), str(iv)], "pi-shuffle-raises-fde")
    assert r["verdict"] == cl.REPRODUCED and len(r["intervals"]) == 3
    m = cl.Matcher([load_results(str(seeds)), load_results(str(iv))])
    t = cl.load_paper_table("prompt-interventions")
    assert m.for_row(t, None, "Object/target swap").path == str(iv) and not m.notes
    assert m.for_row(t, None, "Correct BBox + visual").path == str(iv)
    assert m.for_row(cl.load_paper_table("baseline-results"), None, "BBox + visual").path == str(seeds)
    assert m.notes == [f"several results have variant vision_bbox_and_bbox: used {iv}",  # the folder, not a label
                       f"several results have variant vision_bbox_and_bbox: used {seeds}"]


PHASE_KEYS = ("approach", "pre_grasp", "grasp", "transport", "placement")


def with_phases(folder: Path, fde: dict[str, list[float]]) -> Path:
    """Give a fake score folder a phases/summary.json: each condition's FDE in the five phases."""
    (folder / "phases").mkdir()
    scopes = {"all": {c: {p: {"metrics": {"fde_cm": x}} for p, x in zip(PHASE_KEYS, v, strict=True)}
                      for c, v in fde.items()}}
    (folder / "phases" / "summary.json").write_text(json.dumps({"schema": "spvtp-phase-summary", "scopes": scopes}))
    return folder


def test_an_interventions_effect_is_measured_on_its_own_checkpoint(tmp_path: Path) -> None:
    """The phase claims set each shuffle against BBox + visual: with a correct-prompt folder over other seeds
    beside the interventions folder, the BBox + visual row is the interventions' own correct prompt (its
    checkpoint, its seed), not the mean of the other seeds, which would mix a seed's luck into the effect."""
    seeds, _ = fake_score_folder(tmp_path / "seeds", "vision_bbox_and_bbox")
    iv, _ = fake_score_folder(tmp_path / "iv", "vision_bbox_and_bbox",
                              {"correct": 0.0, "shuffle-object": 1.0, "shuffle-target": 2.0}, seeds=(42,))
    with_phases(seeds, {"correct": [10.0, 10.0, 10.0, 5.0, 5.0]})
    # +40% in the first three phases and +10% in the last two for the object, the other way round for the target
    with_phases(iv, {"correct": [10.0] * 5, "shuffle-object": [14.0, 14.0, 14.0, 11.0, 11.0],
                     "shuffle-target": [11.0, 11.0, 11.0, 14.0, 14.0]})
    loaded = [load_results(str(seeds)), load_results(str(iv))]
    for cid in ("ph-shuffled-object-early", "ph-object-acquisition-target-delivery"):
        (r,), _ = cl.check_results(loaded, [cid], resamples=1000)
        assert r["verdict"] == cl.REPRODUCED, r
        bbv = {k: v for k, v in r["values"].items() if "BBox + visual" in k}
        assert sorted(bbv.values()) == [10.0] * 5 and all(k.startswith("phase-analysis: iv (as") for k in bbv)
    # against the other seeds' mean (5 cm in the late phases) the object's effect would look late: not reproduced
    m = cl.Matcher(loaded)
    t = cl.load_paper_table("phase-analysis")
    assert m.for_row(t, None, "BBox + visual") is loaded[0]
    claim = next(c for c in cl.select(["ph-shuffled-object-early"]))
    paired = cl.paired_matcher(claim, m)
    assert paired.paired is loaded[1] and paired.for_row(t, None, "BBox + visual") is loaded[1]
    assert paired.for_row(t, None, "No prompt") is None  # another variant's row is matched as before
    # a claim with no intervention row, or interventions without the correct prompt, keep the matcher
    assert cl.paired_matcher(next(iter(cl.select(["ph-bbv-late"]))), m) is m
    no_correct, _ = fake_score_folder(tmp_path / "nc", "vision_bbox_and_bbox", {"shuffle-object": 1.0}, seeds=(42,))
    m2 = cl.Matcher([loaded[0], load_results(str(no_correct))])
    assert cl.paired_matcher(claim, m2) is m2


def test_mixed_protocols_are_refused(tmp_path: Path) -> None:
    a, _ = fake_score_folder(tmp_path / "a", "none")
    b, _ = fake_score_folder(tmp_path / "b", "vision_bbox_and_bbox", protocol_id="e" * 64)
    with pytest.raises(ConfigError, match="different protocols"):
        cl.check_results([load_results(str(a)), load_results(str(b))])
    rows, _ = cl.check_results([load_results(str(a)), load_results(str(b))], resamples=1000,
                               allow_mixed_protocols=True)
    assert {r["verdict"] for r in rows} <= set(cl.Verdict)
    assert not any(r["kind"] != "sentence" for r in rows)  # the paper's own consistency checks are not run


def test_claims_and_report_cli(tmp_path: Path) -> None:
    f = folders(tmp_path, offset=3.0)
    code, out = run("claims", "--results", str(f["bbv"][0]), "--results", str(f["none"][0]), "--resamples", "1000",
                    "--format", "json")
    assert code == 0, out
    rows = {r["id"]: r for r in json.loads(out)["claims"]}
    assert rows["pb-bbv-lowers-pos-fde"]["verdict"] == cl.REPRODUCED
    assert rows["ph-bbv-late"]["verdict"] == cl.MISSING  # no phases/ in a fake folder
    code, out = run("report", "--results", f"mine={f['bbv'][0]}", "--results", f"base={f['none'][0]}",
                    "--resamples", "1000", "--out", str(tmp_path / "rep"))
    assert code == 0, out
    text = (tmp_path / "rep" / "report.md").read_text()
    assert "f" * 64 in text and "spvtp-bench" in text and "`pb-bbv-lowers-pos-fde` | reproduced" in text
    assert "**Table `baseline-results`**" in text and "| mine |" in text
    tex = tmp_path / "rep" / "tables" / "baseline-results.tex"
    assert tex.is_file() and "\\label{tab:spvtp-baseline-results}" in tex.read_text()  # not the paper's label
    assert not (tmp_path / "rep" / "tables" / "phase-analysis.tex").exists()  # nothing to fill it with
    assert "`phase-analysis`: mine: no phases/summary.json" in text
    saved = json.loads((tmp_path / "rep" / "claims.json").read_text())
    assert saved["protocol_ids"] == ["f" * 64]
    code, out = run("claims", "--results", str(tmp_path / "nothing"))
    assert code == 2 and out.startswith("error: ") and "results not found" in out


def test_the_protocol_document_lists_every_claim_and_table() -> None:
    from spvtp_bench.reporting.paper.tables import TABLE_LABELS

    doc = (Path(__file__).resolve().parents[2] / "protocols" / "tables.md").read_text(encoding="utf-8")
    assert [c.id for c in cl.claims() if c.kind == "sentence" and f"`{c.id}`" not in doc] == []
    assert [label for label in TABLE_LABELS if f"`{label}`" not in doc] == []


# ----------------------------------------------------------------------------------------------------------
# what the details say, and the dataset paragraph


def test_without_intervals_the_verdict_is_not_enough_data(tmp_path: Path) -> None:
    """Without per-sample values there is no interval: the direction alone is "not enough data", never
    "reproduced" (rows without a seed in common are not compared at all: ``test_claims_seeds.py``)."""
    bbv, _ = fake_score_folder(tmp_path / "bbv", "vision_bbox_and_bbox", seed=1)
    nops, _ = fake_score_folder(tmp_path / "nops", "none", {"correct": 3.0}, seed=1, per_sample=False)
    r = check([str(bbv), str(nops)], "pb-bbv-lowers-pos-fde")
    assert r["verdict"] == cl.NOT_ENOUGH and "per_sample.parquet missing" in r["intervals"][0]["note"]
    assert "has no interval" in r["detail"] and r["seeds"] == [0, 1, 2]


def test_details_name_the_users_results_not_the_papers_model(tmp_path: Path) -> None:
    """A user's own SPOT run stands for SPOT's row under its own name (another model does not: see
    ``test_claims_seeds.py``)."""
    path, _ = fake_score_folder(tmp_path / "mine", "vision_bbox_and_bbox", seeds=(0,), per_sample=False,
                                model="spot-vision_bbox_and_bbox")
    code, out = run("claims", "--results", f"eval/mine={path}", "--claim", "ext-scene-hierarchy",
                    "--claim", "ext-spot-best-translation", "--resamples", "1000", "--format", "json")
    assert code == 0, out
    rows = {r["id"]: r for r in json.loads(out)["claims"]}
    r = rows["ext-scene-hierarchy"]
    assert r["verdict"] != cl.MISSING and "eval/mine (as SPOT) Pos. (cm)" in r["detail"]
    assert not re.search(r"(?<!as )SPOT", r["detail"] + " ".join(r["values"]))
    assert all(k.startswith("external-baselines: eval/mine (as SPOT), ") for k in r["values"])
    named, _ = fake_score_folder(tmp_path / "spot", "vision_bbox_and_bbox", seeds=(0,), per_sample=False)  # any model
    r = check([f"SPOT={named}"], "ext-scene-hierarchy")
    assert "(as SPOT)" not in r["detail"] and "SPOT Pos." in r["detail"]  # named after the row: its own name


DATASET_IDS = ("ds-design-episodes", "ds-scene-episodes-total", "ds-split-episodes-total", "ds-scene-samples-total",
               "ds-split-samples-total", "ds-samples-per-episode", "ds-samples-from-length", "ds-steps-about-50",
               "ds-samples-about-110k")


def test_claims_paper_checks_the_dataset_paragraph(paper: dict) -> None:
    """45 x 20 + 45 x 20 + 22 x 45 x 1 = 2,790 episodes, not the statistics' 2,841 (931 / 919 / 991); "about 50
    steps" against a mean of 59.7; the statistics' sample and episode counts add up."""
    assert all(i in paper for i in DATASET_IDS)
    d = paper["ds-design-episodes"]
    assert d["stated"] == ["2,841", "931", "919", "991"] and d["recomputed"] == ["2,790", "900", "900", "990"]
    assert d["agreement"] == cl.DISAGREES and d["per_value"] == [cl.DISAGREES] * 4
    s = paper["ds-steps-about-50"]
    assert s["recomputed"] == ["50", "59.7"] and s["per_value"] == [cl.AGREES, cl.DISAGREES]
    for i in ("ds-scene-episodes-total", "ds-split-episodes-total"):
        assert paper[i]["recomputed"] == ["2,841"] and paper[i]["agreement"] == cl.AGREES
    for i in ("ds-scene-samples-total", "ds-split-samples-total"):
        assert paper[i]["recomputed"] == ["112,856"] and paper[i]["agreement"] == cl.AGREES
    assert paper["ds-samples-per-episode"]["recomputed"] == [f"{112_856 / 2_841:.2f}"]
    assert paper["ds-samples-from-length"]["recomputed"] == ["39.70"]
    assert paper["ds-samples-about-110k"]["agreement"] == cl.AGREES
    code, out = run("claims", "--paper", "--claim", "ds-design-episodes")
    assert code == 0 and "ds-design-episodes  [dataset text]  DISAGREES" in out
    rows, _ = cl.check_results([], list(DATASET_IDS), resamples=1000)
    assert rows == []  # results have no dataset numbers: --paper only


@pytest.mark.skipif(not PAPER_SOURCE.is_file(), reason="the paper's source (../shared/reference) is not checked out")
def test_the_dataset_numbers_are_the_papers() -> None:
    """Each number of ``claims.DATASET`` is printed in the paper's dataset text, as the paper prints it."""
    text = PAPER_SOURCE.read_text(encoding="utf-8")
    printed = set(re.findall(r"\d[\d,]*(?:\.\d+)?", text))
    for name, (value, half) in cl.DATASET.items():
        shown = f"{value:,.1f}" if half else f"{value:,.0f}"
        assert shown in printed or (name in ("horizon", "history") and f"={value:.0f}$" in text.replace(" ", "")), name
    for phrase in ("45 object--target combinations and 20 episodes per combination",
                   "22 randomly cluttered subscenes, each covering the 45 combinations with one episode",
                   "about 50 trajectory steps", "roughly 110K", "approximately five seconds long at 30 fps",
                   "stride 3"):
        assert phrase in text, phrase
