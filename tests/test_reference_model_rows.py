"""The committed reference models beside the baselines: the demo's rows scored from every model's prediction files
(``demo.reference_model_rows``) and the encoder folders of SPOT read into the paper's tables
(``results.reference_results``)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any

import pytest
from click.testing import CliRunner

from spvtp_bench.cli import main

REFERENCE = Path(__file__).resolve().parents[1] / "reference_results"


# --- demo: every reference model's predictions ---------------------------------------------------------------------


@pytest.fixture(scope="module")
def prediction_files(tiny_root: Path, tiny_manifest_path: Path, tmp_path_factory: pytest.TempPathFactory,
                     ) -> dict[str, Path]:
    """Prediction files on the tiny protocol, made by two simple baselines (standing in for the models' own)."""
    out = tmp_path_factory.mktemp("reference-model-predictions")
    files = {}
    for predictor, seed in (("mean-chunk", 0), ("zero-motion", 0), ("zero-motion", 1)):
        f = out / f"{predictor}-seed{seed}.parquet"
        r = CliRunner().invoke(main, ["predict", "--predictor", predictor, "--data-root", str(tiny_root),
                                      "--manifest", str(tiny_manifest_path), "--variant", "vision_bbox_and_bbox",
                                      "--seed", str(seed), "--quiet", "--out", str(f)])
        assert r.exit_code == 0, r.output
        files[f.stem] = f
    return files


def put(files: dict[str, Path], root: Path, layout: dict[str, str]) -> Path:
    """Copy prediction files into a reference root: ``{"spot/predictions/none/seed0.parquet": "mean-chunk-seed0"}``."""
    for dest, src in layout.items():
        (root / dest).parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(files[src], root / dest)
    return root


def set_protocol(f: Path, protocol_id: str) -> None:
    """Make a prediction file claim another protocol."""
    import pyarrow.parquet as pq

    table = pq.read_table(f)
    meta = dict(table.schema.metadata)
    meta[b"spvtp.protocol_id"] = protocol_id.encode()
    pq.write_table(table.replace_schema_metadata(meta), f)


@pytest.fixture(scope="module")
def protocol_id(tiny_gt: Path) -> str:
    return str(json.loads((tiny_gt / "protocol.json").read_text())["protocol_id"])


TWO_MODELS = {"spot/predictions/none/seed0.parquet": "mean-chunk-seed0",
              "lerobot/predictions/act/seed0.parquet": "zero-motion-seed0",
              "lerobot/predictions/act/seed1.parquet": "zero-motion-seed1"}


def test_the_models_list_names_each_committed_folder_and_its_label() -> None:
    from spvtp_bench.demo import REFERENCE_MODELS

    assert REFERENCE_MODELS == (("SPOT random ViT-S", "spot"), ("SPOT EfficientNet-Lite0 frozen", "spot-cpu-pretrained"),
                                ("SPOT EfficientNet-Lite0 fine-tuned", "spot-cpu-finetune"), ("LeRobot", "lerobot"))


def test_each_model_with_predictions_gets_its_rows_scored_as_score_scores_them(
        prediction_files: dict[str, Path], tiny_gt: Path, protocol_id: str, tmp_path: Path) -> None:
    from spvtp_bench.demo import reference_model_rows
    from spvtp_bench.scoring import score

    root = put(prediction_files, tmp_path / "synthetic-small", TWO_MODELS)
    lines: list[str] = []
    rows = reference_model_rows(tiny_gt, tmp_path / "eval", protocol_id, echo=lines.append, root=root)
    assert sorted(rows) == ["LeRobot act", "SPOT random ViT-S none"]
    for name, sub in (("SPOT random ViT-S none", "spot/predictions/none"), ("LeRobot act", "lerobot/predictions/act")):
        want = score(sorted((root / sub).glob("seed*.parquet")), gt_dir=tiny_gt)["all"]
        assert rows[name]["metrics"] == want["metrics"], name
        assert rows[name]["seeds"] == want["seeds"], name
    assert rows["LeRobot act"]["seeds"] == [0, 1] and rows["SPOT random ViT-S none"]["seeds"] == [0]
    assert rows["LeRobot act"]["metrics"] != rows["SPOT random ViT-S none"]["metrics"]  # two predictors: each row its own files
    assert sorted(p.name for p in (tmp_path / "eval").iterdir()) == ["lerobot-act", "spot-none"]
    for folder in ("lerobot-act", "spot-none"):
        assert (tmp_path / "eval" / folder / "all" / "summary.json").is_file()
    assert "[5/6] score SPOT random ViT-S's reference predictions: none, 1 seed(s)" in lines
    assert "[5/6] score LeRobot's reference predictions: act, 2 seed(s)" in lines


def test_the_encoder_folders_are_labelled_by_their_encoder(
        prediction_files: dict[str, Path], tiny_gt: Path, protocol_id: str, tmp_path: Path) -> None:
    from spvtp_bench.demo import reference_model_rows

    root = put(prediction_files, tmp_path / "synthetic-small",
               {"spot-cpu-pretrained/predictions/none/seed0.parquet": "mean-chunk-seed0",
                "spot-cpu-finetune/predictions/vision_bbox_and_bbox/seed0.parquet": "mean-chunk-seed0"})
    rows = reference_model_rows(tiny_gt, tmp_path / "eval", protocol_id, echo=lambda _: None, root=root)
    assert sorted(rows) == ["SPOT EfficientNet-Lite0 fine-tuned vision_bbox_and_bbox", "SPOT EfficientNet-Lite0 frozen none"]
    assert sorted(p.name for p in (tmp_path / "eval").iterdir()) == [
        "spot-cpu-finetune-vision_bbox_and_bbox", "spot-cpu-pretrained-none"]


def test_a_model_whose_predictions_are_for_another_protocol_is_left_out_with_a_note(
        prediction_files: dict[str, Path], tiny_gt: Path, protocol_id: str, tmp_path: Path) -> None:
    """The other models are still scored; the note names the command that regenerates the model's files."""
    from spvtp_bench.demo import reference_model_rows

    root = put(prediction_files, tmp_path / "synthetic-small", TWO_MODELS)
    set_protocol(root / "spot/predictions/none/seed0.parquet", "0" * 64)
    lines: list[str] = []
    rows = reference_model_rows(tiny_gt, tmp_path / "eval", protocol_id, echo=lines.append, root=root)
    assert sorted(rows) == ["LeRobot act"]
    (note,) = [line for line in lines if "not shown" in line]
    assert note.strip().startswith(f"SPOT random ViT-S's reference predictions ({root / 'spot' / 'predictions'})")
    assert "0000000000000000" in note and protocol_id[:16] in note and "`spvtp-bench spot reference`" in note
    assert not (tmp_path / "eval" / "spot-none").exists()

    set_protocol(root / "lerobot/predictions/act/seed0.parquet", "0" * 64)
    lines.clear()
    assert reference_model_rows(tiny_gt, tmp_path / "eval2", protocol_id, echo=lines.append, root=root) == {}
    notes = [line for line in lines if "not shown" in line]
    assert len(notes) == 2 and "LeRobot's reference predictions" in notes[1]
    assert "`spvtp-bench lerobot reference`" in notes[1]


def test_one_sub_folder_for_another_protocol_leaves_out_the_whole_model(
        prediction_files: dict[str, Path], tiny_gt: Path, protocol_id: str, tmp_path: Path) -> None:
    """As the code stands: the sub-folders are read in name order and the first one made for another protocol drops
    every row of that model: every file is checked before any is scored, so no eval folder of it is written."""
    from spvtp_bench.demo import reference_model_rows

    root = put(prediction_files, tmp_path / "synthetic-small",
               {"spot/predictions/bbox/seed0.parquet": "mean-chunk-seed0",
                "spot/predictions/none/seed0.parquet": "mean-chunk-seed0",
                "spot/predictions/vision_bbox/seed0.parquet": "mean-chunk-seed0",
                "lerobot/predictions/act/seed0.parquet": "zero-motion-seed0"})
    set_protocol(root / "spot/predictions/none/seed0.parquet", "0" * 64)
    lines: list[str] = []
    rows = reference_model_rows(tiny_gt, tmp_path / "eval", protocol_id, echo=lines.append, root=root)
    assert sorted(rows) == ["LeRobot act"]  # not "SPOT bbox" nor "SPOT vision_bbox"
    assert sum("not shown" in line for line in lines) == 1
    assert not (tmp_path / "eval" / "spot-bbox").exists() and not (tmp_path / "eval" / "spot-vision_bbox").exists()


def test_a_later_seed_for_another_protocol_is_caught_before_scoring(
        prediction_files: dict[str, Path], tiny_gt: Path, protocol_id: str, tmp_path: Path) -> None:
    """Every seed's file is checked, not only the first: a stale seed1 is a note, never a scoring error."""
    from spvtp_bench.demo import reference_model_rows

    root = put(prediction_files, tmp_path / "synthetic-small",
               {"spot/predictions/none/seed0.parquet": "zero-motion-seed0",
                "spot/predictions/none/seed1.parquet": "zero-motion-seed1"})
    set_protocol(root / "spot/predictions/none/seed1.parquet", "0" * 64)
    lines: list[str] = []
    assert reference_model_rows(tiny_gt, tmp_path / "eval", protocol_id, echo=lines.append, root=root) == {}
    assert sum("not shown" in line for line in lines) == 1 and not (tmp_path / "eval").exists()


def test_an_unfinished_plans_predictions_are_not_shown(
        prediction_files: dict[str, Path], tiny_gt: Path, protocol_id: str, tmp_path: Path) -> None:
    """A folder of `spot reference --collect-only --partial` ("complete": false) is left out, as in the README."""
    from spvtp_bench.demo import reference_model_rows

    root = put(prediction_files, tmp_path / "synthetic-small",
               {"spot-cpu-pretrained/predictions/none/seed0.parquet": "zero-motion-seed0",
                "spot/predictions/none/seed0.parquet": "mean-chunk-seed0"})
    (root / "spot-cpu-pretrained" / "runs.json").write_text(json.dumps({"complete": False, "runs": []}))
    rows = reference_model_rows(tiny_gt, tmp_path / "eval", protocol_id, echo=lambda _: None, root=root)
    assert sorted(rows) == ["SPOT random ViT-S none"]
    (root / "spot-cpu-pretrained" / "runs.json").write_text(json.dumps({"complete": True, "runs": []}))
    rows = reference_model_rows(tiny_gt, tmp_path / "eval2", protocol_id, echo=lambda _: None, root=root)
    assert sorted(rows) == ["SPOT EfficientNet-Lite0 frozen none", "SPOT random ViT-S none"]


def test_no_reference_predictions_no_rows(tiny_gt: Path, protocol_id: str, tmp_path: Path) -> None:
    from spvtp_bench.demo import reference_model_rows

    lines: list[str] = []
    (tmp_path / "empty").mkdir()
    assert reference_model_rows(tiny_gt, tmp_path / "eval", protocol_id, echo=lines.append, root=tmp_path / "empty") == {}
    assert reference_model_rows(tiny_gt, tmp_path / "eval", protocol_id, echo=lines.append,
                                root=tmp_path / "missing") == {}
    (tmp_path / "empty" / "spot" / "predictions" / "none").mkdir(parents=True)  # a sub-folder without seed files
    assert reference_model_rows(tiny_gt, tmp_path / "eval", protocol_id, echo=lines.append, root=tmp_path / "empty") == {}
    assert lines == [] and not (tmp_path / "eval").exists()


# --- the paper's tables: SPOT's encoder folders ---------------------------------------------------------------------

PRETRAINED = "SPOT pretrained frozen EfficientNet-Lite0"
FINETUNED = "SPOT pretrained fine-tuned EfficientNet-Lite0"


def reference_root(tmp_path: Path, runs: dict[str, Any] | None = None, spot: bool = True) -> Path:
    """A copy of the committed synthetic-small rows (the baselines' JSONs and, unless ``spot`` is False, ``spot/``
    without its prediction files), with ``spot-cpu-pretrained/none`` a copy of ``spot/none`` (and ``runs`` as its
    runs.json) and ``spot-cpu-finetune/`` one score folder and the interventions' summary."""
    src = REFERENCE / "synthetic-small"
    dst = tmp_path / "reference_results" / "synthetic-small"
    dst.mkdir(parents=True)
    for f in src.glob("*.json"):
        shutil.copyfile(f, dst / f.name)
    shutil.copytree(src / "interventions", dst / "interventions")
    if spot:
        shutil.copytree(src / "spot", dst / "spot", ignore=shutil.ignore_patterns("predictions"))
    shutil.copytree(src / "spot" / "none", dst / "spot-cpu-pretrained" / "none")
    if runs is not None:
        (dst / "spot-cpu-pretrained" / "runs.json").write_text(json.dumps(runs))
    shutil.copytree(src / "spot" / "vision_bbox_and_bbox", dst / "spot-cpu-finetune" / "vision_bbox_and_bbox")
    (dst / "spot-cpu-finetune" / "interventions").mkdir()
    shutil.copyfile(src / "spot" / "interventions" / "vision_bbox_and_bbox-s42.json",
                    dst / "spot-cpu-finetune" / "interventions" / "vision_bbox_and_bbox-s42.json")
    return dst.parent


def test_the_encoder_folders_give_rows_named_by_their_encoder(tmp_path: Path) -> None:
    from spvtp_bench.reporting.paper.results import SPOT_ENCODER_FOLDERS, reference_results

    assert [(f, label) for f, label, _ in SPOT_ENCODER_FOLDERS] == [
        ("spot", "SPOT"), ("spot-cpu-pretrained", PRETRAINED), ("spot-cpu-finetune", FINETUNED)]
    root = reference_root(tmp_path, runs={"preset": "cpu-pretrained", "complete": True})
    out, notes = reference_results("small", root)
    by_name = {r.name: r for r in out}
    committed, _ = reference_results("small")  # the repository's rows, without its own encoder folders
    base = {r.name for r in committed if not r.name.startswith((PRETRAINED, FINETUNED, "LeRobot"))}
    assert set(by_name) == base | {
        f"{PRETRAINED} (none)", f"{FINETUNED} (vision_bbox_and_bbox)",
        f"{FINETUNED} (vision_bbox_and_bbox-s42, interventions)"}
    src = REFERENCE / "synthetic-small" / "spot"
    for name, summary in ((f"{PRETRAINED} (none)", src / "none" / "all" / "summary.json"),
                          (f"{FINETUNED} (vision_bbox_and_bbox)", src / "vision_bbox_and_bbox" / "all" / "summary.json"),
                          (f"{FINETUNED} (vision_bbox_and_bbox-s42, interventions)",
                           src / "interventions" / "vision_bbox_and_bbox-s42.json")):
        assert by_name[name].summaries["all"]["metrics"] == json.loads(summary.read_text())["metrics"], name
        assert by_name[name].origin == "reference synthetic-small"
    pretrained = by_name[f"{PRETRAINED} (none)"]
    assert pretrained.path == "reference_results/synthetic-small/spot-cpu-pretrained/none"
    assert pretrained.scenes == by_name["SPOT (none)"].scenes and pretrained.scenes  # the scenes' summaries too
    for scene in pretrained.scenes:
        assert pretrained.summaries[scene]["metrics"] == by_name["SPOT (none)"].summaries[scene]["metrics"]
    assert not any("not shown" in n or "not available" in n for n in notes)


def test_the_interventions_row_brings_its_committed_phases(tmp_path: Path) -> None:
    """The phase tables' intervention cells (shuffled object per phase, ...) are filled from the committed
    ``interventions/<run>/phases/summary.json``; without it the row has the summary only."""
    from spvtp_bench.reporting.paper.results import reference_results

    root = reference_root(tmp_path)
    name = f"{FINETUNED} (vision_bbox_and_bbox-s42, interventions)"
    out, _ = reference_results("small", root)
    assert {r.name: r for r in out}[name].phases is None
    phases = json.loads((REFERENCE / "synthetic-small" / "spot" / "vision_bbox_and_bbox" / "phases" / "summary.json")
                        .read_text())
    f = root / "synthetic-small" / "spot-cpu-finetune" / "interventions" / "vision_bbox_and_bbox-s42" / "phases"
    f.mkdir(parents=True)
    (f / "summary.json").write_text(json.dumps(phases))
    out, _ = reference_results("small", root)
    by_name = {r.name: r for r in out}
    assert by_name[name].phases == phases
    assert [n for n in by_name if n.startswith(FINETUNED)] == [f"{FINETUNED} (vision_bbox_and_bbox)", name]


def test_an_unfinished_plan_is_not_shown_and_a_note_names_its_folder(tmp_path: Path) -> None:
    from spvtp_bench.reporting.paper.results import reference_results

    root = reference_root(tmp_path, runs={"preset": "cpu-pretrained", "complete": False, "runs": []})
    out, notes = reference_results("small", root)
    names = {r.name for r in out}
    assert not any(n.startswith(PRETRAINED) for n in names)
    assert f"{FINETUNED} (vision_bbox_and_bbox)" in names and "SPOT (none)" in names  # the other folders stay
    (note,) = [n for n in notes if "unfinished" in n]
    assert note.startswith(f"{PRETRAINED} reference rows: not shown")
    assert "reference_results/synthetic-small/spot-cpu-pretrained" in note and str(tmp_path) not in note


def test_an_encoder_folder_without_runs_json_counts_as_complete(tmp_path: Path) -> None:
    from spvtp_bench.reporting.paper.results import reference_results

    out, _ = reference_results("small", reference_root(tmp_path))
    assert f"{PRETRAINED} (none)" in {r.name for r in out}


def test_the_encoder_folders_are_read_without_spots_own(tmp_path: Path) -> None:
    from spvtp_bench.reporting.paper.results import reference_results

    out, notes = reference_results("small", reference_root(tmp_path, spot=False))
    names = {r.name for r in out}
    assert f"{PRETRAINED} (none)" in names and not any(n.startswith("SPOT (") for n in names)
    assert any(n.startswith("SPOT reference rows: not available yet") for n in notes)


RANDOM_INIT, FROZEN, FINE_TUNED = ("ViT-S/14, random init (frozen)", "EfficientNet-Lite0, ImageNet (frozen)",
                                   "EfficientNet-Lite0, ImageNet (fine-tuned)")


def _markdown(root: Path, label: str = "ablation-vision-encoder-type") -> str:
    from spvtp_bench.reporting.paper.render import make_tables, render_markdown

    (view,) = make_tables([label], reference="small", reference_root=root)
    return render_markdown(view)


def test_the_encoder_table_has_one_row_per_encoder(tmp_path: Path) -> None:
    from spvtp_bench.reporting.paper.results import encoder_reference_results

    root = reference_root(tmp_path, runs={"preset": "cpu-pretrained", "complete": True})
    # the pretrained folder holds no `vision_bbox_and_bbox` (a copy of spot/none only): its row is missing, said
    src = REFERENCE / "synthetic-small" / "spot" / "vision_bbox_and_bbox"
    out, notes = encoder_reference_results("small", root)
    assert [r.name for r in out] == [RANDOM_INIT, FINE_TUNED]
    assert [r.path for r in out] == ["reference_results/synthetic-small/spot/vision_bbox_and_bbox",
                                     "reference_results/synthetic-small/spot-cpu-finetune/vision_bbox_and_bbox"]
    for r in out:  # the score folder whole: its summary and the scenes'
        assert r.summaries["all"]["metrics"] == json.loads((src / "all" / "summary.json").read_text())["metrics"]
        assert r.scenes and all(r.summaries[x]["metrics"] == json.loads((src / x / "summary.json").read_text())[
            "metrics"] for x in r.scenes)
    assert notes[0] == (f"{FROZEN}: no reference row yet (reference_results/synthetic-small/spot-cpu-pretrained/"
                        "vision_bbox_and_bbox does not exist; `spvtp-bench spot reference --preset cpu-pretrained` "
                        "writes it)")
    assert "`vision_bbox_and_bbox`" in notes[-1] and len(notes) == 2
    text = _markdown(root)
    for name in (RANDOM_INIT, FINE_TUNED):
        assert text.count(f"| {name} |") == 4, name  # All and the three scenes
    # nothing else of the reference folder: no baseline, no other variant, no interventions
    assert "SPOT" not in text.split("Rows:")[0].split("| Split |")[1] and "mean-chunk" not in text
    assert "no reference row yet" in text

    shutil.copytree(src, root / "synthetic-small" / "spot-cpu-pretrained" / "vision_bbox_and_bbox")
    out, notes = encoder_reference_results("small", root)
    assert [r.name for r in out] == [RANDOM_INIT, FROZEN, FINE_TUNED] and len(notes) == 1


def test_the_encoder_table_leaves_out_an_unfinished_plan(tmp_path: Path) -> None:
    from spvtp_bench.reporting.paper.results import encoder_reference_results

    root = reference_root(tmp_path, runs={"preset": "cpu-pretrained", "complete": False})
    shutil.copytree(REFERENCE / "synthetic-small" / "spot" / "vision_bbox_and_bbox",
                    root / "synthetic-small" / "spot-cpu-pretrained" / "vision_bbox_and_bbox")
    out, notes = encoder_reference_results("small", root)
    assert [r.name for r in out] == [RANDOM_INIT, FINE_TUNED]
    assert notes[0] == (f"{FROZEN}: not shown, reference_results/synthetic-small/spot-cpu-pretrained holds an "
                        "unfinished plan (its finished runs only, for `spvtp-bench spot reference` to reuse)")
    assert f"| {FROZEN} |" not in _markdown(root)


def test_an_encoder_folder_of_changed_settings_is_not_named_after_its_encoder(tmp_path: Path) -> None:
    from spvtp_bench.reporting.paper.results import encoder_reference_results

    root = reference_root(tmp_path, runs={"preset": "cpu-pretrained", "complete": True,
                                          "settings": ["freeze_backbone=false"]})
    shutil.copytree(REFERENCE / "synthetic-small" / "spot" / "vision_bbox_and_bbox",
                    root / "synthetic-small" / "spot-cpu-pretrained" / "vision_bbox_and_bbox")
    out, notes = encoder_reference_results("small", root)
    assert [r.name for r in out] == [RANDOM_INIT, FINE_TUNED]
    assert notes[0] == (f"{FROZEN}: not shown, the runs of reference_results/synthetic-small/spot-cpu-pretrained "
                        "changed the preset's configuration (--set freeze_backbone=false), so they stand for "
                        "another model")


def test_tables_without_table_show_the_encoder_rows_in_the_encoder_table(tmp_path: Path) -> None:
    from spvtp_bench.reporting.paper.render import make_tables, render_markdown

    root = reference_root(tmp_path, runs={"preset": "cpu-pretrained", "complete": True})
    views = {v.label: v for v in make_tables(reference="small", reference_root=root)}
    text = render_markdown(views["ablation-vision-encoder-type"])
    assert f"|  | {RANDOM_INIT} |" in text and f"|  | {FINE_TUNED} |" in text
    assert "not added" not in text
    # a user's row that names no encoder still stays out of it
    mine = REFERENCE / "synthetic-small" / "spot" / "none"
    views = {v.label: v for v in make_tables(rows=[f"mine={mine}"], reference="small", reference_root=root)}
    text = render_markdown(views["ablation-vision-encoder-type"])
    assert f"|  | {RANDOM_INIT} |" in text and "| mine |" not in text and "mine: not added" in text


def test_no_paper_and_no_fitting_reference_row_is_refused() -> None:
    r = CliRunner().invoke(main, ["tables", "--table", "ablation-vision-encoder-type", "--reference", "tiny",
                                  "--no-paper"])
    assert r.exit_code != 0 and "nothing to show" in r.output and "Traceback" not in r.output, r.output
    r = CliRunner().invoke(main, ["tables", "--table", "baseline-results", "--reference", "tiny", "--no-paper",
                                  "--format", "markdown"])
    assert r.exit_code == 0 and "| mean-chunk |" in r.output, r.output


def test_a_report_notes_only_the_tables_it_shows(tmp_path: Path) -> None:
    from spvtp_bench.reporting.paper.report import write_report

    mine = REFERENCE / "synthetic-small" / "spot" / "none"
    write_report([f"mine={mine}"], tmp_path / "r", reference="small", resamples=1000)
    text = (tmp_path / "r" / "report.md").read_text()
    assert "`ablation-vision-encoder-type`" in text.split("Tables these results cannot fill:")[1]
    assert "the encoder rows" not in text  # that table is not shown: nor are its notes
    assert "the simple baselines' reference rows" in text


def test_every_other_table_keeps_every_reference_row(tmp_path: Path) -> None:
    root = reference_root(tmp_path, runs={"preset": "cpu-pretrained", "complete": True})
    text = _markdown(root, "baseline-results")
    for name in (f"{PRETRAINED} (none)", f"{FINETUNED} (vision\\_bbox\\_and\\_bbox)", "SPOT (none)", "mean-chunk"):
        assert f"| {name} |" in text, name
    assert RANDOM_INIT not in text


def test_the_cli_encoder_table_reads_the_committed_folders() -> None:
    r = CliRunner().invoke(main, ["tables", "--table", "ablation-vision-encoder-type", "--reference", "small",
                                  "--format", "markdown"])
    assert r.exit_code == 0, r.output
    assert f"|  | {RANDOM_INIT} |" in r.output and "mean-chunk" not in r.output


# --- which tables take which reference rows ------------------------------------------------------------------------


def test_the_interventions_row_is_only_in_the_tables_of_prompt_conditions(tmp_path: Path) -> None:
    """A checkpoint's interventions summary repeats, at the correct prompt, that run's row of its variant folder:
    a table of the correct prompt only (external-baselines) shows it once, a table of conditions takes it."""
    from spvtp_bench.reporting.paper.results import ReferenceRows

    refs = ReferenceRows("small", reference_root(tmp_path))
    iv = "SPOT (vision_bbox_and_bbox-s42, interventions)"
    external, _ = refs("external-baselines")
    names = [r.name for r in external]
    assert iv not in names and "SPOT (vision_bbox_and_bbox)" in names
    assert len(names) == len(set(names))
    conditions, _ = refs("prompt-interventions")
    assert iv in {r.name for r in conditions}


def test_the_lerobot_folder_gives_one_row_per_policy_and_none_while_unfinished(tmp_path: Path) -> None:
    from spvtp_bench.reporting.paper.results import reference_results

    root = reference_root(tmp_path)
    act = root / "synthetic-small" / "lerobot" / "act"
    shutil.copytree(REFERENCE / "synthetic-small" / "lerobot" / "act", act)
    by_name = {r.name: r for r in reference_results("small", root)[0]}
    row = by_name["LeRobot ACT"]
    assert row.path == "reference_results/synthetic-small/lerobot/act" and row.scenes
    assert row.summaries["all"]["metrics"] == json.loads((act / "all" / "summary.json").read_text())["metrics"]
    (act.parent / "runs.json").write_text(json.dumps({"complete": False, "runs": []}))
    assert "LeRobot ACT" not in {r.name for r in reference_results("small", root)[0]}


def test_tables_reference_small_repeats_no_row_and_shows_lerobot() -> None:
    r = CliRunner().invoke(main, ["tables", "--reference", "small", "--table", "external-baselines"])
    assert r.exit_code == 0, r.output
    rows = [line.split("&")[0].strip() for line in r.output.splitlines() if line.startswith("    ") and "&" in line]
    main_part = rows[:rows.index("LeRobot ACT") + 1]
    assert len(main_part) == len(set(main_part)), main_part
    assert not any("interventions" in row for row in rows)
