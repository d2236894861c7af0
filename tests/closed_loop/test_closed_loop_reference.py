"""The closed-loop reference plan: its commands, and end to end at tiny (the simple baselines only: no SPOT
checkpoint exists there, so those models are listed as missing, and the agreement is over the baselines)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from spvtp_bench.reference import closed_loop as ref


def test_the_plan_names_every_model_and_trains_only_what_the_spot_plan_does_not(tmp_path: Path) -> None:
    names = [m.name for m in ref.models()]
    assert len(names) == len(set(names)) == 5 + 7 + 4 + 1 + 4 * 2
    steps = ref.plan(ref.Options(scale="tiny"), tmp_path)
    trains = [s for s in steps if s.stage == "train"]
    assert len(trains) == 7 + 4 * 3  # every SPOT checkpoint, none trained by a SPOT plan here (ACT: never)
    run = tmp_path / "runs" / "bbox-s42"
    run.mkdir(parents=True)
    (run / "run.json").write_text("{}")  # the SPOT plan trains it (running or finished): never a second training
    again = [s for s in ref.plan(ref.Options(scale="tiny"), tmp_path) if s.stage == "train"]
    assert len(again) == len(trains) - 1
    assert all("$W/runs/bbox-s42" not in s.shown() for s in again)
    assert not [s for s in ref.plan(ref.Options(scale="tiny", train=False), tmp_path) if s.stage == "train"]
    rollouts = [s for s in steps if s.stage == "rollout"]
    assert len(rollouts) == 5 + 7 + 4 * 3 + 3 + 4 * 2
    assert len([s for s in steps if s.stage == "score"]) == len(rollouts)  # each seed scored on its own
    assert any("--condition swap" in s.shown() for s in rollouts)
    swaps = [s.shown() for s in rollouts if "--condition swap" in s.shown()]
    assert len(swaps) == 2 and any("runs/cpu-pretrained/vision_bbox_and_bbox-s42" in x for x in swaps)
    act = [s.shown() for s in rollouts if "--predictor lerobot" in s.shown()]
    assert [("--seed 42" in a, "--seed 0" in a, "--seed 1" in a) for a in act] == [
        (True, False, False), (False, True, False), (False, False, True)]
    # the LeRobot round trip's own checkpoints and frames, as its predictions were made
    assert all("policy=$W/lerobot/runs/act-s" in a and "resize_images=true" in a for a in act)
    assert "$W/lerobot/runs/act-s0/checkpoints/000300/pretrained_model" in act[1]


def test_act_waits_for_its_checkpoint_and_for_the_lerobot_environment(tmp_path: Path, monkeypatch) -> None:
    import importlib.util

    steps = [s for s in ref.plan(ref.Options(scale="tiny"), tmp_path)
             if s.name in ("predict-lerobot-act-s42", "rollout-lerobot-act-s42")]
    assert len(steps) == 2
    lines: list[str] = []
    runner = ref.Runner(tmp_path, echo=lines.append)
    ran: list[str] = []
    monkeypatch.setattr(ref.engine.Runner, "_one", lambda self, step: ran.append(step.name))
    for s in steps:
        runner._one(s)
    assert not ran and len(lines) == 2
    assert all("no finished LeRobot checkpoint at" in x and "lerobot reference --work" in x for x in lines)
    policy = tmp_path / "lerobot" / "runs" / "act-s42" / "checkpoints" / "000300" / "pretrained_model"
    policy.mkdir(parents=True)
    (policy / "model.safetensors").write_bytes(b"x")
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "lerobot" else real(name, *a))
    lines.clear()
    runner._one(steps[0])
    assert not ran and "needs the [lerobot] extra" in lines[0] and "from that environment" in lines[0]
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: object() if name == "lerobot" else real(name, *a))
    runner._one(steps[1])
    assert ran == ["rollout-lerobot-act-s42"]


@pytest.mark.slow
def test_end_to_end_at_tiny_without_trainings(tmp_path: Path) -> None:
    work, root = tmp_path / "w", tmp_path / "reference_results"
    o = ref.Options(scale="tiny", train=False)
    lines: list[str] = []
    ref.run_plan(o, work, echo=lines.append)
    assert any("not yet (no finished checkpoint" in x for x in lines)
    dest = ref.collect(o, work, reference_root=root, n_resamples=200)
    listed = json.loads((dest / "models.json").read_text())["models"]
    assert [m["model"] for m in listed if m["finished"]] == list(ref.BASELINES)
    assert all(m["finished_seeds"] == [0] for m in listed if m["finished"])
    both = json.loads((dest / "agreement.json").read_text())
    assert both["grasp"]["outcome"] == "grasp" and both["grasp"]["n_models"] == 5
    ag = both["success"]
    assert ag["n_models"] == 5 and [r["metric"] for r in ag["metrics"]] == ["fde_cm", "pos_l2_cm", "s10_pct",
                                                                           "combined10_pct"]
    assert json.loads((dest / "calibration" / "calibration.json").read_text())["checks"][0]["check"] == "replay"
    assert (dest / "models" / "zero-motion" / "seed0" / "rollouts.parquet").is_file()
    findings = json.loads((dest / "findings.json").read_text())["findings"]
    assert all("missing" in f for f in findings)  # every finding needs SPOT
    text = ref.readme_block(dest)
    assert "| zero-motion | `vision_bbox_and_bbox` | correct | 0 |" in text and "not finished yet" in text
    assert str(work) not in (dest / "models.json").read_text() + (dest / "commands.md").read_text()
    assert not [f for f in dest.rglob("*") if f.is_file() and str(work).encode() in f.read_bytes()]
    from click.testing import CliRunner

    from spvtp_bench.cli import main

    r = CliRunner().invoke(main, ["plot", "agreement", str(dest), "--out", str(tmp_path / "fig")])
    assert r.exit_code == 0, r.output
    assert (tmp_path / "fig" / "closed-loop-agreement.png").read_bytes()[:4] == b"\x89PNG"
    bad = CliRunner().invoke(main, ["plot", "agreement", str(tmp_path), "--out", str(tmp_path / "f2")])
    assert bad.exit_code != 0 and "holds no agreement.json" in bad.output
    lines.clear()
    ref.run_plan(o, work, echo=lines.append)  # a rerun does nothing new
    assert not any(x.startswith("$ ") for x in lines)
