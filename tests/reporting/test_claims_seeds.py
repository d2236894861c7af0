"""`claims --results` (issue 24, sections 2 and 3): a verdict compares its rows at the seeds all of them have and
names them; a phase or pick/place group below the minimum of episodes is not enough data; a claim checked on
only part of its cells is "partly checked"; another model never stands for SPOT; `--applicable`."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

from spvtp_bench.cli import main
from spvtp_bench.metrics.core import VALUE_KEYS
from spvtp_bench.reporting.paper import claims as cl
from spvtp_bench.reporting.paper.results import load_results, load_score_folder
from spvtp_bench.scoring import MIN_EPISODES
from tests.reporting.paper_fakes import SCENES, _summary, fake_score_folder, fake_values

PROTOCOL = "f" * 64


def run(*args: str) -> tuple[int, str]:
    r = CliRunner().invoke(main, list(args))
    return r.exit_code, r.output


def seeded_folder(path: Path, variant: str, offset_by_seed: dict[int, float],
                  conditions: dict[str, float] | None = None, model: str = "fake", n_episodes: int = 24) -> Path:
    """A fake score folder whose every metric is moved by ``offset_by_seed[seed]`` (errors up, rates down) at
    each seed, on top of each condition's offset: so a seed's values and the mean over seeds say different
    things. The per-sample values go into ``per_sample.parquet``, their per-seed means into the summaries."""
    seeds = tuple(offset_by_seed)
    df = fake_values(conditions or {"correct": 0.0}, seeds, n_episodes, 5, 0.2, 1, 7)
    for s, d in offset_by_seed.items():
        at = df["seed"] == s
        for k in VALUE_KEYS:
            df.loc[at, k] += (-d if k.endswith("_pct") else d)
    for scope in ("all", *SCENES):
        (path / scope).mkdir(parents=True, exist_ok=True)
        (path / scope / "summary.json").write_text(json.dumps(_summary(df, scope, model, variant, PROTOCOL, seeds)))
    df.to_parquet(path / "per_sample.parquet")
    return path


def per_seed_fde(path: Path, seed: int, condition: str = "correct") -> float:
    doc = json.loads((path / "all" / "summary.json").read_text())
    return next(p["metrics"]["fde_cm"] for p in doc["per_condition"][condition]["per_seed"] if p["seed"] == seed)


def check(specs: list[str], cid: str, **kw: object) -> dict:
    (row,), _ = cl.check_results([load_results(s) for s in specs], [cid], resamples=1000, **kw)  # type: ignore[arg-type]
    return row


# ----------------------------------------------------------------------------------------------------------
# the common seeds


@pytest.fixture()
def ap_rows(tmp_path: Path) -> dict[str, Path]:
    """The additional-prompt-metrics rows of ``ap-target-explains-gain``: No prompt over seeds 0, 1 and 42 whose
    mean (FDE 12) is close to Object only's seed 42 (12) but whose seed 42 (14) is not; Target only and BBox +
    visual at the no-prompt gain."""
    return {"none": seeded_folder(tmp_path / "none", "none", {0: 1.0, 1: 1.0, 42: 4.0}),
            "object": seeded_folder(tmp_path / "object_only", "object_only", {42: 2.0}),
            "target": seeded_folder(tmp_path / "target_only", "target_only", {42: 0.5}),
            "bbv": seeded_folder(tmp_path / "bbv", "vision_bbox_and_bbox", {0: 0.0, 1: 0.0, 42: 0.0})}


def test_a_verdict_compares_its_rows_at_their_common_seeds(ap_rows: dict[str, Path]) -> None:
    """Object only (seed 42) against No prompt's seed 42, not its three-seed mean: the issue's flip."""
    r = check([str(p) for p in ap_rows.values()], "ap-target-explains-gain")
    assert r["verdict"] == cl.NOT_REPRODUCED and "Object only is not close" in r["detail"]
    assert r["seeds"] == [42]
    values = {k.split(": ", 1)[1]: v for k, v in r["values"].items()}
    assert values["none (as No prompt), FDE (cm)"] == pytest.approx(per_seed_fde(ap_rows["none"], 42))
    assert values["bbv (as BBox + visual), FDE (cm)"] == pytest.approx(per_seed_fde(ap_rows["bbv"], 42))
    # the three-seed mean alone would have said "close"
    mean = json.loads((ap_rows["none"] / "all" / "summary.json").read_text())["metrics"]["fde_cm"]
    assert abs(cl.rel(values["Object only, FDE (cm)"], mean)) < 100 * cl.SIMILAR
    # with every row over the same three seeds nothing is reduced
    r3 = check([str(ap_rows["none"]), str(ap_rows["bbv"])], "pb-bbv-lowers-pos-fde")
    assert r3["seeds"] == [0, 1, 42]


def test_at_seeds_is_the_mean_of_the_per_seed_values(tmp_path: Path) -> None:
    """``Results.at_seeds`` against the obvious reference: each metric's mean and sample std (ddof 1) over the
    chosen seeds of the per-sample values, in every scope."""
    path, df = fake_score_folder(tmp_path / "f", "none", {"correct": 0.0, "swap": 1.0}, seeds=(0, 1, 2, 42))
    res = load_results(str(path)).at_seeds((1, 42))
    keep = df[df.seed.isin([1, 42])]
    for scope, scene in (("all", None), ("scene2", "scene2")):
        block = res.summaries[scope]["per_condition"]["swap"]
        d = keep[keep.condition == "swap"] if scene is None else keep[(keep.condition == "swap") & (keep.scene == scene)]
        per_seed = d.groupby("seed")["fde_cm"].mean().to_numpy()
        assert block["metrics"]["fde_cm"] == pytest.approx(per_seed.mean())
        assert block["metrics_std"]["fde_cm"] == pytest.approx(per_seed.std(ddof=1))
        assert [p["seed"] for p in block["per_seed"]] == [1, 42] and block["seeds"] == [1, 42]
    assert res.seeds == [1, 42] and res.at_seeds((42,)).summaries["all"]["metrics_std"]["fde_cm"] is None


def test_rows_without_a_common_seed_are_not_enough_data(tmp_path: Path) -> None:
    bbv = seeded_folder(tmp_path / "bbv", "vision_bbox_and_bbox", {0: 0.0, 1: 0.0, 2: 0.0})
    none = seeded_folder(tmp_path / "none", "none", {3: 3.0, 4: 3.0, 5: 3.0})
    r = check([str(bbv), str(none)], "pb-bbv-lowers-pos-fde")
    assert r["verdict"] == cl.NOT_ENOUGH and r["intervals"] == [] and r["seeds"] == []
    assert "no seed in common" in r["detail"]
    assert "bbv (as BBox + visual) has seeds 0, 1, 2" in r["detail"]
    assert "none (as No prompt) has seeds 3, 4, 5" in r["detail"]


def test_an_interval_resamples_the_common_seeds_only(tmp_path: Path) -> None:
    """BBox + visual over three seeds against Target only at seed 42: a paired interval at seed 42 (it used to
    be "unpaired seeds"), whose delta is the seed-42 difference of the per-sample values."""
    bbv = seeded_folder(tmp_path / "bbv", "vision_bbox_and_bbox", {0: 5.0, 1: 5.0, 42: 0.0})
    target = seeded_folder(tmp_path / "target", "target_only", {42: 2.0})
    r = check([str(bbv), str(target)], "pb-full-prompt-further")
    assert len(r["intervals"]) == 3 and all("delta" in iv for iv in r["intervals"]), r["intervals"]
    assert r["seeds"] == [42]
    iv = r["intervals"][0]  # Pos. L2: BBox + visual minus Target only
    a = pd.read_parquet(bbv / "per_sample.parquet")
    b = pd.read_parquet(target / "per_sample.parquet")
    want = a[a.seed == 42].pos_l2_cm.mean() - b[b.seed == 42].pos_l2_cm.mean()
    assert iv["seeds"] == [42] and iv["delta"] == pytest.approx(want, abs=1e-9) and iv["ci_high"] < 0
    assert r["verdict"] == cl.REPRODUCED, r


def test_a_spread_claim_needs_two_common_seeds(tmp_path: Path) -> None:
    visual = seeded_folder(tmp_path / "visual", "vision_bbox", {0: 0.0, 1: 1.0})
    bbv = seeded_folder(tmp_path / "bbv", "vision_bbox_and_bbox", {1: 0.0, 2: 0.0})
    r = check([str(visual), str(bbv)], "pb-bbv-stabler")
    assert r["verdict"] == cl.NOT_ENOUGH and r["seeds"] == [1] and "two or more seeds in common" in r["detail"]


def test_every_report_names_the_seeds_of_each_verdict(ap_rows: dict[str, Path], tmp_path: Path) -> None:
    args = ["claims", *(x for p in ap_rows.values() for x in ("--results", str(p))), "--resamples", "1000",
            "--claim", "ap-target-explains-gain", "--claim", "pb-bbv-lowers-pos-fde", "--claim", "is-rgb-only"]
    code, out = run(*args, "--format", "json")
    assert code == 0, out
    rows = {r["id"]: r for r in json.loads(out)["claims"]}
    assert rows["ap-target-explains-gain"]["seeds"] == [42] and rows["pb-bbv-lowers-pos-fde"]["seeds"] == [0, 1, 42]
    code, out = run(*args, "--format", "markdown")
    assert "| seeds 42 |" in out and "| seeds 0, 1, 42 |" in out
    assert "| claim | verdict | form checked | intervals (95%) | seeds | detail |" in out
    line = next(x for x in out.splitlines() if "`pb-bbv-lowers-pos-fde`" in x)
    assert line.split("|")[2].strip() == cl.REPRODUCED and line.split("|")[4].count("[") == 2  # columns kept
    code, out = run(*args)
    assert "    on: seeds 42" in out and "    on: seeds 0, 1, 42" in out


# ----------------------------------------------------------------------------------------------------------
# phase and pick/place groups


PHASE_KEYS = ("approach", "pre_grasp", "grasp", "transport", "placement")
LABELS = ["Approach", "Pre-grasp", "Grasp/occl.", "Transport", "Placement"]


def with_phases(folder: Path, fde: dict[str, list[float]], n_samples: list[int],
                n_episodes: list[int] | None = None) -> Path:
    """A phases/summary.json: each condition's FDE per phase over one seed (42), with the phases' sample counts
    and, where given, episode counts."""
    (folder / "phases").mkdir()

    def block(x: float, i: int) -> dict:
        m = {"fde_cm": x, "n_samples": n_samples[i]}
        b = {"metrics": m, "metrics_std": {"fde_cm": None}, "per_seed": [{"seed": 42, "metrics": m}]}
        return b | ({"n_episodes": n_episodes[i]} if n_episodes else {})
    scopes = {"all": {c: {p: block(x, i) for i, (p, x) in enumerate(zip(PHASE_KEYS, v, strict=True))}
                      for c, v in fde.items()}}
    doc = {"schema": "spvtp-phase-summary", "phases": list(PHASE_KEYS), "phase_labels": LABELS, "scopes": scopes}
    (folder / "phases" / "summary.json").write_text(json.dumps(doc))
    return folder


ROLES = {"correct": [10.0] * 5, "shuffle-object": [14.0, 14.0, 14.0, 11.0, 11.0],
         "shuffle-target": [11.0, 11.0, 11.0, 14.0, 14.0]}


def interventions(tmp_path: Path, n_samples: list[int], n_episodes: list[int] | None = None) -> Path:
    path, _ = fake_score_folder(tmp_path / "iv", "vision_bbox_and_bbox",
                                {"correct": 0.0, "shuffle-object": 1.0, "shuffle-target": 2.0}, seeds=(42,))
    return with_phases(path, ROLES, n_samples, n_episodes)


def test_a_phase_claim_over_too_few_episodes_is_not_enough_data(tmp_path: Path) -> None:
    """The issue's case: the form holds, but the approach phase rests on one episode and pre-grasp on six."""
    iv = interventions(tmp_path, [4, 23, 42, 166, 283], [1, 6, 11, 24, 24])
    r = check([str(iv)], "ph-object-acquisition-target-delivery")
    assert r["verdict"] == cl.NOT_ENOUGH and r["seeds"] == [42]
    assert "Approach: 1 episode; Pre-grasp: 6 episodes" in r["detail"] and f"needs {MIN_EPISODES}" in r["detail"]
    assert "Grasp/occl." not in r["detail"]  # eleven episodes: enough
    # the late phases alone have enough episodes
    assert check([str(iv)], "ph-shuffled-target-late")["verdict"] == cl.REPRODUCED
    # every phase with enough episodes: the form decides
    ok = interventions(tmp_path / "ok", [40, 40, 42, 166, 283], [10, 12, 11, 24, 24])
    assert check([str(ok)], "ph-object-acquisition-target-delivery")["verdict"] == cl.REPRODUCED


def test_without_episode_counts_a_phase_with_few_samples_is_too_small(tmp_path: Path) -> None:
    """No episodes recorded and no ground truth to count them on: four samples cannot be ten episodes, but
    twenty-three could be, so only the approach is named, and a note says what could not be counted."""
    iv = interventions(tmp_path, [4, 23, 42, 166, 283])
    rows, notes = cl.check_results([load_results(str(iv))], ["ph-object-acquisition-target-delivery"],
                                   resamples=1000)
    assert rows[0]["verdict"] == cl.NOT_ENOUGH
    assert "Approach: 4 samples (so at most 4 episodes)" in rows[0]["detail"] and "Pre-grasp" not in rows[0]["detail"]
    assert any(f"no episodes per phase for {iv}" in n and "--gt" in n for n in notes)


def test_a_pick_place_group_records_its_episodes(tmp_path: Path) -> None:
    """pick_place/summary.json records each stage's episodes: a stage of fewer than the minimum is named."""
    place_fde = {"vision_bbox_and_bbox": 5.0, "none": 10.0, "target_only": 7.0}
    paths = []
    for variant, place in place_fde.items():
        path, _ = fake_score_folder(tmp_path / variant, variant)
        stages = {}
        for stage, fde, n_ep in (("pick", 10.0, 12), ("place", place, 7)):
            m = {k: (50.0 if k.endswith("_pct") else fde) for k in VALUE_KEYS}
            stages[stage] = {"metrics": m, "n_episodes": n_ep, "per_seed": [{"seed": s, "metrics": m} for s in (0, 1, 2)]}
        doc = {"schema": "spvtp-pick-place-summary",
               "subsets": {"all": {"task_half": {"correct": stages}, "contact_window": {"correct": stages}}}}
        (path / "pick_place").mkdir()
        (path / "pick_place" / "summary.json").write_text(json.dumps(doc))
        paths.append(str(path))
    r = check(paths, "pp-bbv-place-half")  # 5 against 10 cm: half, but over 7 episodes
    assert r["verdict"] == cl.NOT_ENOUGH and "Task half place: 7 episodes" in r["detail"], r
    assert "Contact +-15 place: 7 episodes" in r["detail"] and "Task half pick" not in r["detail"]


@pytest.fixture(scope="module")
def tiny_interventions(tiny_gt: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A noisy model on the tiny protocol under the correct prompt and both shuffles (seed 42), scored with
    every output: real phases/summary.json (which records no episodes per phase) and per_sample.parquet."""
    from spvtp_bench.reporting.paper.results import score_into
    from spvtp_bench.submission import load_gt, write_predictions
    from tests.reporting.fake_submissions import noisy

    gt = load_gt(tiny_gt)
    base = tmp_path_factory.mktemp("tiny-iv")
    pred = base / "pred"
    pred.mkdir()
    for k, cond in enumerate(("correct", "shuffle-object", "shuffle-target")):
        write_predictions(pred / f"{cond}.parquet", gt.sample_ids, noisy(gt, k, 0.01 + 0.02 * k), gt.protocol_id,
                          "spot-vision_bbox_and_bbox", seed=42, condition=cond, variant="vision_bbox_and_bbox")
    score_into(sorted(pred.glob("*.parquet")), base / "eval", tiny_gt)
    return base / "eval"


def test_phase_episodes_are_counted_on_the_ground_truth(tiny_interventions: Path, tiny_gt: Path) -> None:
    """Where the phase summary records no episodes, they are counted on the bundle's own segmentation: the
    distinct episodes of the samples whose endpoint lies in each phase (checked here with a loop over samples)."""
    from spvtp_bench.analysis.segmentation import segment_bundle
    from spvtp_bench.submission import load_gt

    phases = json.loads((tiny_interventions / "phases" / "summary.json").read_text())
    assert "n_episodes" not in phases["scopes"]["all"]["correct"]["approach"]
    gt = load_gt(tiny_gt)
    labels = segment_bundle(gt).sample_labels(gt.episode_keys, np.asarray(gt.t), gt.horizon)
    want: dict[int, set[str]] = {}
    for i in range(len(gt.sample_ids)):
        want.setdefault(int(labels.endpoint_phase[i]), set()).add(str(gt.episode_keys[i]))
    res = load_score_folder(tiny_interventions, "iv")
    rows, notes = cl.check_results([res], ["ph-object-acquisition-target-delivery", "ph-shuffled-target-late"],
                                   resamples=1000, gt_dir=tiny_gt)
    assert not any("no episodes per phase" in n for n in notes)
    for r in rows:  # the tiny protocol has fewer than ten validation episodes in all
        assert r["verdict"] == cl.NOT_ENOUGH, r
    text = rows[0]["detail"]
    for k, label in enumerate(LABELS):
        n = len(want.get(k, ()))
        if n:
            assert f"{label}: {n} episode{'s' if n != 1 else ''}" in text, (label, n, text)


# ----------------------------------------------------------------------------------------------------------
# partly checked, SPOT's rows, --applicable


def test_a_claim_on_part_of_its_cells_is_partly_checked(tmp_path: Path) -> None:
    bbv = seeded_folder(tmp_path / "bbv", "vision_bbox_and_bbox", {0: 0.0, 1: 0.0})
    none = seeded_folder(tmp_path / "none", "none", {0: 3.0, 1: 3.0})
    r = check([str(bbv), str(none)], "abstract-prompting-reduces-errors")  # 2 of its 5 rows
    assert r["verdict"] == cl.PARTLY and "checked on 4 of 10 cells" in r["detail"] and len(r["intervals"]) == 2
    assert "row 'Target only'" in r["detail"]  # what is missing
    worse = seeded_folder(tmp_path / "worse", "vision_bbox_and_bbox", {0: 5.0, 1: 5.0})
    assert check([str(worse), str(none)], "abstract-prompting-reduces-errors")["verdict"] == cl.NOT_REPRODUCED
    rows = [cl.check_claim_on_results(c, cl.Matcher([load_results(str(bbv)), load_results(str(none))]), 1000)
            for c in cl.select(["abstract-prompting-reduces-errors", "pb-bbv-lowers-pos-fde", "is-rgb-only"])]
    assert cl.verdict_counts(rows) == "3 claims: 2 checked on these results (1 reproduced, 1 partly checked), " \
                                      "1 inputs missing"
    md = cl.results_report(rows, markdown=True)
    assert "- **partly checked**: " in md and all(f"- **{v}**" in md for v in cl.Verdict)


def test_another_model_stands_for_no_spot_row(tmp_path: Path) -> None:
    """`claims --results eval/ridge`: a ridge model with SPOT's variant is not SPOT in the external baselines
    (it was "ridge (as SPOT)"), still stands for its prompt row in the prompt tables, and the notes name the
    folder as given."""
    ridge = seeded_folder(tmp_path / "eval" / "ridge", "vision_bbox_and_bbox", {0: 0.0}, model="ridge")
    none = seeded_folder(tmp_path / "eval" / "ridge-none", "none", {0: 3.0}, model="ridge")
    loaded = [load_results(str(ridge)), load_results(str(none))]
    rows, notes = cl.check_results(loaded, ["ext-scene-hierarchy", "ext-spot-best-translation",
                                            "pb-bbv-lowers-pos-fde"], resamples=1000)
    by = {r["id"]: r for r in rows}
    assert by["ext-scene-hierarchy"]["verdict"] == cl.MISSING and by["ext-spot-best-translation"]["verdict"] == cl.MISSING
    assert not any("as SPOT" in json.dumps(r) for r in rows)
    assert any(n.startswith(f"{ridge}: model ridge is not SPOT") for n in notes)
    assert by["pb-bbv-lowers-pos-fde"]["verdict"] == cl.REPRODUCED
    assert "ridge (as BBox + visual)" in json.dumps(by["pb-bbv-lowers-pos-fde"]["values"])
    spot = seeded_folder(tmp_path / "eval" / "spot", "vision_bbox_and_bbox", {0: 0.0}, model="spot-vision_bbox_and_bbox")
    r = check([str(spot)], "ext-scene-hierarchy")
    assert r["verdict"] != cl.MISSING and "spot (as SPOT)" not in r["detail"]  # SPOT's own folder: its own name
    r = check([f"SPOT={ridge}"], "ext-scene-hierarchy")  # named after the row: the user's choice
    assert r["verdict"] != cl.MISSING


def test_applicable_lists_only_the_claims_the_results_can_check(tmp_path: Path) -> None:
    bbv = seeded_folder(tmp_path / "bbv", "vision_bbox_and_bbox", {0: 0.0, 1: 0.0})
    none = seeded_folder(tmp_path / "none", "none", {0: 3.0, 1: 3.0})
    base = ["claims", "--results", str(bbv), "--results", str(none), "--resamples", "1000"]
    code, full = run(*base, "--format", "json")
    assert code == 0, full
    every = json.loads(full)
    code, out = run(*base, "--applicable", "--format", "json")
    assert code == 0, out
    doc = json.loads(out)
    kept = [r["id"] for r in every["claims"] if r["verdict"] != cl.MISSING]
    assert [r["id"] for r in doc["claims"]] == kept and 0 < len(kept) < len(every["claims"])
    n = len(every["claims"])
    assert doc["summary"].startswith(f"{n} claims: {len(kept)} checked on these results (")
    assert doc["summary"].endswith(f", {n - len(kept)} inputs missing (left out: --applicable)")
    assert set(doc["verdicts"]) == {str(v) for v in cl.Verdict} and cl.is_claims_output(doc)
    code, out = run(*base, "--applicable", "--format", "markdown")
    assert "inputs missing |" not in out and "(left out: --applicable)" in out
    code, out = run("claims", "--paper", "--applicable")
    assert code == 2 and "--applicable" in out
