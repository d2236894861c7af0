"""``spvtp-bench spot reference`` end to end on the tiny scale with a test-sized SPOT: every command of the plan
runs as its own process, and the folder it writes is what the README and the tables read."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

pytest.importorskip("torch")
pytest.importorskip("timm")
pytest.importorskip("diffusers")
pytest.importorskip("accelerate")

from click.testing import CliRunner  # noqa: E402

from spvtp_bench.cli import main  # noqa: E402
from spvtp_bench.reference import spot as sr  # noqa: E402
from spvtp_bench.reference import spot_readme as srm  # noqa: E402
from spvtp_bench.reporting.paper.results import reference_results  # noqa: E402

MICRO = ['backbone_kwargs={"depth": 1, "embed_dim": 48, "num_heads": 2}', "backbone_image_size=28", "dim=32",
         "fusion_layers=1", "fusion_heads=2", "decoder_layers=1", "decoder_heads=2", "global_batch=8", "epochs=1",
         "warmup_steps=0", "val_batches=1", "val_every=1"]


def test_reference_plan_runs_end_to_end_on_tiny(tiny_root: Path, tmp_path: Path, private_store: Path) -> None:
    work = tmp_path / "work"
    work.mkdir()
    (work / "egospt-tiny").symlink_to(tiny_root)  # the session's synthetic data: the synth stage is skipped
    ref = tmp_path / "ref"
    (ref / "synthetic-tiny").mkdir(parents=True)
    args = ["spot", "reference", "--scale", "tiny", "--work", str(work), "--run", "vision_bbox_and_bbox:42",
            "--run", "none:42", "--jobs", "2", "--resamples", "1000", "--allow-few-episodes",
            "--reference-root", str(ref), *[x for s in MICRO for x in ("--set", s)]]
    r = CliRunner().invoke(main, args)
    assert r.exit_code == 0, r.output
    assert "synth: done already" in r.output
    dest = ref / "synthetic-tiny" / "spot"
    runs = json.loads((dest / "runs.json").read_text())
    assert [(x["variant"], x["seed"]) for x in runs["runs"]] == [("vision_bbox_and_bbox", 42), ("none", 42)]
    assert all(x["global_step"] > 0 and x["validation"] for x in runs["runs"])
    assert runs["settings"] == MICRO
    for v in ("vision_bbox_and_bbox", "none"):
        s = json.loads((dest / v / "all" / "summary.json").read_text())
        assert s["variant"] == v and s["seeds"] == [42] and s["predictor_options"] == {
            "checkpoint": f"$W/runs/{v}-s{{seed}}"}
        assert (dest / v / "phases" / "summary.json").is_file()
        # each sample's scalar metric values (what the claims resample), not the per-step arrays
        import pyarrow.parquet as pq

        cols = pq.read_schema(dest / v / "per_sample.parquet").names
        assert {"seed", "sample_id", "episode_key", "fde_cm"} <= set(cols) and not any("step" in c for c in cols)
        assert [p.name for p in (dest / v).rglob("*.parquet")] == ["per_sample.parquet"]
    c = json.loads((dest / "compare" / "vision_bbox_and_bbox-vs-none.json").read_text())
    assert c["difference"] == "A - B" and c["seeds"] == [42] and c["few_episodes"]
    claims = (dest / "claims.md").read_text()
    assert "pb-bbv-lowers-pos-fde" in claims and str(work) not in claims
    iv = json.loads((dest / "interventions" / "vision_bbox_and_bbox-s42.json").read_text())
    assert len(iv["per_condition"]) == 14
    # the scored predictions are committed beside, scratch paths scrubbed; `demo` scores them to the same numbers
    import pyarrow.parquet as pq

    from spvtp_bench.demo import spot_reference_rows

    for v in ("vision_bbox_and_bbox", "none"):
        f = dest / sr.PREDICTIONS_DIR / v / "seed42.parquet"
        meta = pq.read_schema(f).metadata
        assert json.loads(meta[b"spvtp.predictor_options"]) == {"checkpoint": f"$W/runs/{v}-s{{seed}}"}
        assert str(work).encode() not in b"".join(meta.values())
        assert pq.read_table(f).column("actions") == pq.read_table(work / "preds" / v / "seed42.parquet").column(
            "actions")
    pid = json.loads((work / "gt" / "protocol.json").read_text())["protocol_id"]
    rows = spot_reference_rows(work / "gt", tmp_path / "demo-eval", pid, echo=lambda _l: None,
                               folder=dest / sr.PREDICTIONS_DIR)
    for v in ("vision_bbox_and_bbox", "none"):
        s = json.loads((dest / v / "all" / "summary.json").read_text())
        assert rows[f"SPOT {v}"]["metrics"] == pytest.approx(s["metrics"], rel=1e-9)
    o = sr.Options(scale="tiny", runs=(("vision_bbox_and_bbox", (42,)), ("none", (42,))), settings=tuple(MICRO),
                   resamples=1000, allow_few_episodes=True)
    assert (dest / "commands.md").read_text() == sr.commands_text(o)

    # the committed layout is what the tables read: one SPOT row per variant
    rows, _ = reference_results("tiny", ref)
    assert {x.name for x in rows} >= {"SPOT (vision_bbox_and_bbox)", "SPOT (none)",
                                      "SPOT (vision_bbox_and_bbox-s42, interventions)"}
    assert len(next(x for x in rows if x.name.endswith("interventions)")).conditions) == 14
    table = srm.spot_table(ref / "synthetic-tiny")
    assert "SPOT, BBox + visual" in table and "SPOT, no prompt" in table
    assert "Prompted minus no-prompt SPOT: FDE" in srm.spot_finding(ref / "synthetic-tiny")

    # collecting again from the same outputs gives the same bytes (timing aside)
    before = {p.relative_to(dest): p.read_bytes() for p in dest.rglob("*") if p.is_file() and p.name != "timing.json"}
    r = CliRunner().invoke(main, [*args, "--collect-only"])
    assert r.exit_code == 0, r.output
    after = {p.relative_to(dest): p.read_bytes() for p in dest.rglob("*") if p.is_file() and p.name != "timing.json"}
    assert after == before

    # --verify retrains one committed run from its commands in an empty folder: on this machine, bit for bit
    vw = tmp_path / "verify"
    vw.mkdir()
    (vw / "egospt-tiny").symlink_to(tiny_root)
    r = CliRunner().invoke(main, ["spot", "reference", "--scale", "tiny", "--work", str(vw), "--verify", "none:42",
                                  "--reference-root", str(ref), "--resamples", "1000", "--allow-few-episodes"])
    assert r.exit_code == 0, r.output
    assert "verify spot none:42: bit-identical" in r.output
    assert "validation FDE epoch 1" in r.output and "conditions: the same as the committed run's" in r.output
    report = json.loads((vw / "verify" / "none-s42.json").read_text())
    assert report["bit_identical"] and report["training"]["loss"]["max_abs_difference"] == 0.0
    assert report["training"]["loss"]["steps_compared"] >= 1
    assert all(m["difference"] == 0.0 for m in report["metrics"].values())
    assert not (vw / "eval").exists() and not (vw / "compare").exists()  # one run remade, nothing else
    r = CliRunner().invoke(main, ["spot", "reference", "--scale", "tiny", "--work", str(vw), "--verify", "point:42",
                                  "--reference-root", str(ref)])
    assert r.exit_code == 2 and "holds no run point:42" in r.output and "none:42" in r.output
