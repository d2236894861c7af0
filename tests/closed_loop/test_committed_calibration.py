"""The committed calibration of the twin on synthetic-small holds what the protocol promises.

Regenerate: ``spvtp-bench closed-loop calibrate --data-root <synth --scale small --seed 0> --manifest
protocols/synthetic-small/split_manifest.json --out reference_results/synthetic-small/closed-loop/calibration``.
"""

from __future__ import annotations

import json
from pathlib import Path

from spvtp_bench.closed_loop.run import RULES, read_rollouts

FOLDER = Path(__file__).resolve().parents[2] / "reference_results" / "synthetic-small" / "closed-loop" / "calibration"


def test_the_committed_calibration_passes_under_todays_rules() -> None:
    doc = json.loads((FOLDER / "calibration.json").read_text())
    assert doc["rules"] == RULES and doc["passes"] is True
    open_loop = json.loads((FOLDER.parents[1] / "zero-motion.json").read_text())  # the same protocol
    assert doc["protocol_id"] == open_loop["protocol_id"]
    checks = {c["check"]: c for c in doc["checks"]}
    assert checks["replay"]["success"] >= 0.95 and checks["replay"]["n"] == 24
    assert [f["defect"] for f in checks["replay"]["failures"]] == ["release_lost"]
    assert checks["replay-physical"]["success"] == 1.0 and checks["zero-motion"]["success"] == 0.0
    assert checks["expert"]["success"] == 1.0 and checks["expert-perturbed"]["success"] == 1.0
    assert checks["expert-perturbed"]["start_offset_m"] == 0.05
    for name in ("demonstration-future", "zero-motion", "expert", "expert-perturbed"):
        rows = read_rollouts(FOLDER / name)
        assert len(rows) == 24
        assert sum(r["success"] for r in rows) / 24 == checks[name]["success"]


def test_the_readme_tables_show_the_closed_loop_success_of_the_same_models(tmp_path: Path) -> None:
    from spvtp_bench.reference.baselines import reference_table
    from spvtp_bench.reference.spot_readme import spot_table
    from spvtp_bench.reporting.paper.results import (
        NOT_ROLLED_OUT,
        OTHER_CHECKPOINTS,
        UNVERIFIED,
        closed_loop_rates,
        closed_loop_text,
    )

    small = FOLDER.parents[1]
    rates = closed_loop_rates(small)
    assert {"zero-motion", "constant-velocity", "mean-chunk", "nearest-neighbour", "prompt-retrieval"} <= set(rates)
    assert closed_loop_rates(tmp_path) == {}
    summary = json.loads((small / "interventions" / "prompt-retrieval.json").read_text())
    assert closed_loop_text(rates, "prompt-retrieval", summary) == "0.0 (s0)"
    assert closed_loop_text(rates, "no-such-model", summary) == NOT_ROLLED_OUT
    moved = {**summary, "per_condition": {"correct": {"metrics": {"fde_cm": summary["metrics"]["fde_cm"] + 1e-3}}}}
    assert closed_loop_text(rates, "prompt-retrieval", moved) == OTHER_CHECKPOINTS  # another checkpoint's numbers
    assert reference_table(small).splitlines()[2].endswith("| closed-loop success % (seeds) |")
    cpu = spot_table(small, "cpu")
    assert "| closed-loop success % (seeds) |" in cpu and "| 0.0 (s42) |" in cpu
    assert "closed-loop" not in spot_table(small, "cpu-finetune")  # the closed loop rolls none of its models out
    from spvtp_bench.reference.lerobot import lerobot_blocks

    act = lerobot_blocks(small.parent)["lerobot-small"].splitlines()  # the committed ACT is the one rolled out
    assert act[0].endswith("| C@10 % | closed-loop success % (seeds) |")
    assert next(x for x in act if x.startswith("| LeRobot ACT")).endswith("| 0.0 (s42/0/1) |")
    assert closed_loop_text(rates, "prompt-retrieval", {"seeds": [0, 1], "per_seed": []}) == UNVERIFIED


def test_a_folder_of_other_checkpoints_says_so(tmp_path: Path) -> None:
    """The pretrained table's closed-loop cells hold numbers while the closed loop rolled out its checkpoints;
    once the open-loop folder is of other checkpoints (another FDE at a seed rolled out), "other checkpoints"."""
    import shutil

    from spvtp_bench.reference.spot_readme import spot_table
    from spvtp_bench.reporting.paper.results import OTHER_CHECKPOINTS, closed_loop_rates

    small = FOLDER.parents[1]
    dst = tmp_path / "synthetic-small"
    skip = shutil.ignore_patterns("*.parquet", "predictions")
    for name in ("spot-cpu-pretrained", "closed-loop"):
        shutil.copytree(small / name, dst / name, ignore=skip)
    shutil.copy(small / "prompt-retrieval.json", dst / "prompt-retrieval.json")
    model = "spot-cpu-pretrained-vision_bbox_and_bbox"
    assert model in closed_loop_rates(dst)
    row = next(x for x in spot_table(dst, "cpu-pretrained").splitlines() if "`vision_bbox_and_bbox`" in x)
    assert row.rstrip(" |").endswith(")") and OTHER_CHECKPOINTS not in row  # a number and its seeds
    f = dst / "closed-loop" / "open-loop" / model / "seed42" / "all" / "summary.json"
    doc = json.loads(f.read_text())
    doc["metrics"]["fde_cm"] += 0.01
    f.write_text(json.dumps(doc))
    row = next(x for x in spot_table(dst, "cpu-pretrained").splitlines() if "`vision_bbox_and_bbox`" in x)
    assert row.endswith(f"| {OTHER_CHECKPOINTS} |")
    (dst / "closed-loop" / "models" / model / "seed42" / "summary.json").unlink()  # a damaged folder: left out
    assert model not in closed_loop_rates(dst)


def test_same_checkpoints_compares_the_open_loop_fde_at_every_seed_rolled_out() -> None:
    from spvtp_bench.reporting.paper.results import LoopRate, open_loop_fde, same_checkpoints

    three = {"seeds": [0, 1, 42], "per_seed": [{"seed": 0, "metrics": {"fde_cm": 12.0}},
                                                {"seed": 1, "metrics": {"fde_cm": 13.0}},
                                                {"seed": 42, "metrics": {"fde_cm": 11.5}}]}
    one = {"seeds": [42], "metrics": {"fde_cm": 11.5},
           "per_condition": {"correct": {"metrics": {"fde_cm": 11.5}}, "swap": {"metrics": {"fde_cm": 20.0}}}}
    assert open_loop_fde(three) == {0: 12.0, 1: 13.0, 42: 11.5}
    assert open_loop_fde(three, "swap") == {}  # several seeds: only the summary's own condition per seed
    assert open_loop_fde({**three, "condition": "swap"}) == {}  # a summary of another condition is not correct's
    assert open_loop_fde({**three, "condition": "swap"}, "swap") == {0: 12.0, 1: 13.0, 42: 11.5}
    assert open_loop_fde(one, "swap") == {42: 20.0} and open_loop_fde(one, "missing-target") == {}
    s42 = LoopRate(0.25, (42,), {42: 11.5})
    assert same_checkpoints(s42, three) and same_checkpoints(s42, one)
    assert not same_checkpoints(LoopRate(0.25, (42, 7), {42: 11.5, 7: 9.0}), three)  # a seed the row lacks
    assert same_checkpoints(LoopRate(0.25, (42,), {42: 11.5 * (1 + 1e-12)}), three)  # a float reduction's last bits
    assert not same_checkpoints(LoopRate(0.25, (42,), {42: 11.5 + 1e-4}), three)  # another checkpoint
    assert same_checkpoints(LoopRate(0.0, (42,), {42: 20.0}), one, "swap")
    assert not same_checkpoints(LoopRate(0.0, (42,), {42: 20.0}), three, "swap")


def test_tables_add_the_closed_loop_column_to_the_reference_rows_only() -> None:
    from spvtp_bench.reporting.paper.render import make_tables, render

    base, enc, iv = make_tables(["baseline-results", "ablation-vision-encoder-type", "prompt-interventions"],
                                reference="small")
    md = render(base, "markdown").splitlines()
    head = next(x for x in md if x.startswith("| Prompt |"))
    assert head.endswith("| S@10 (%) | CL success (%) |")
    paper = next(x for x in md if x.startswith("| BBox + visual |"))
    assert paper.endswith("| -- |")  # the paper reports no closed-loop success
    assert next(x for x in md if x.startswith("| zero-motion |")).endswith("| 0.0 |")  # never bold
    assert "**" not in "".join(x.rsplit("|", 2)[-2] for x in md if x.startswith("| "))
    assert any("CL success (%): closed-loop task success in the synthetic twin" in n for n in base.notes)
    latex = render(base, "latex")
    assert "S@10 (\\%) & CL success (\\%) \\\\" in latex and "{lcccccccc}" in latex
    csv = render(base, "csv").splitlines()
    assert csv[0].endswith(",CL success (%)")
    rows = [x for x in render(enc, "markdown").splitlines() if "ViT-S/14, random init (frozen)" in x and
            x.startswith("|")]
    assert len(rows) == 4 and rows[0].endswith("| 0.0 |")  # the all split; the scenes' groups print --
    assert all(r.endswith("| -- |") for r in rows[1:])
    swap = next(x for x in render(iv, "markdown").splitlines() if "interventions), role swap" in x
                and x.startswith("| SPOT (vision"))
    assert swap.endswith("| 0.0 |")  # the seed-42 checkpoint's swap rollouts
    plain, = make_tables(["baseline-results"])  # without reference rows: the paper's layout unchanged
    assert "CL success" not in render(plain, "markdown")
    for view in make_tables(["phase-analysis", "pick-place-analysis", "pick-place-high-confidence"],
                            reference="small"):  # columns of a phase or a stage: the success over every episode is not one
        assert "CL success" not in render(view, "markdown")
