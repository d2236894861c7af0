"""The synthetic EgoSPT generator: layout, determinism, realism properties the benchmark relies on."""

from __future__ import annotations

import hashlib
import json
import re
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from spvtp_bench.cli import main
from spvtp_bench.data.episodes import scan_data_root
from spvtp_bench.synth import generate, plan_episodes, read_truth
from spvtp_bench.synth.generator import FULL_EPISODES
from spvtp_bench.synth.scene import RECEPTACLES, receptacle_primitives, scene_layout
from spvtp_bench.synth.trajectory import TIP_C, plan_trajectory


def tree_digest(root: Path) -> dict[str, str]:
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(root.rglob("*")) if p.is_file()}


def test_same_seed_same_bytes(tiny_root: Path, tmp_path: Path) -> None:
    again = generate(tmp_path / "again", scale="tiny", seed=0, workers=2)  # any number of workers
    assert tree_digest(again) == tree_digest(tiny_root)


def test_layout_matches_egospt(tiny_root: Path) -> None:
    ann = json.loads((tiny_root / "annotations_merged.json").read_text())
    for k in ann:
        assert re.fullmatch(r"scene[123]/put_fork[1-5]_to_(plate|bowl|cup)[1-3]/recording_output_processed/episode_\d{3}/camera_1\.mp4", k)
        d = tiny_root / Path(k).parent
        assert {p.name for p in d.iterdir()} == {"camera_1.mp4", "valid_indices", "pose_interp", "gripper_widths"}
    tasks = Counter(Path(k).parts[0] for k in {str(Path(k).parent.parent.parent) for k in ann})
    assert set(tasks) == {"scene1", "scene2", "scene3"} and min(tasks.values()) >= 2


def test_valid_indices_look_synchronised(tiny_root: Path) -> None:
    eps = scan_data_root(tiny_root).episodes
    assert all(e.valid_indices[0] > 0 for e in eps)  # start after frame 0
    assert any(np.any(np.diff(e.valid_indices) > 1) for e in eps)  # the odd frame is skipped
    assert all(e.video.n_frames > e.valid_indices[-1] for e in eps)


def test_boxes_inside_image_and_prompts_normalised(tiny_root: Path) -> None:
    for e in scan_data_root(tiny_root).episodes:
        for box in e.annotation.normalised():
            assert 0 <= box[0] < box[2] <= 1 and 0 <= box[1] < box[3] <= 1


def test_target_ambiguous_without_prompt() -> None:
    rng = np.random.default_rng(0)
    lay = scene_layout("scene2", 0, 0, rng)
    for kind in ("plate", "bowl", "cup"):
        looks = {tuple((p.kind, p.color, p.radius_m, p.height_m) for p in receptacle_primitives(lay.objects[f"{kind}{j}"])) for j in (1, 2, 3)}
        assert len(looks) == 1  # three identical-looking receptacles of each kind
    assert len(RECEPTACLES) == 9


@pytest.mark.parametrize("scene", ["scene1", "scene2", "scene3"])
def test_pick_and_place_geometry(scene: str) -> None:
    rng = np.random.default_rng(3)
    lay = scene_layout(scene, 5, 0, rng)
    traj = plan_trajectory(lay, "fork2", "bowl1", rng, 1.0, defect=None)
    ph = traj.phase_times_s()
    order = ["approach_start", "pregrasp_start", "grasp_onset", "closure_complete", "transport_start",
             "placement_start", "release_onset", "release_complete", "end"]
    assert [ph[k] for k in order] == sorted(ph[k] for k in order)
    pos, R, g = traj.at(np.array([ph["grasp_onset"], ph["closure_complete"], ph["release_onset"], ph["release_complete"]]))
    tips = pos + np.einsum("nij,j->ni", R, TIP_C)
    fork = lay.objects["fork2"]
    bowl = lay.objects["bowl1"]
    assert np.hypot(tips[0, 0] - fork.x, tips[0, 2] - fork.z) < 0.02  # fingers at the fork when closing
    assert np.hypot(tips[2, 0] - bowl.x, tips[2, 2] - bowl.z) < 0.02  # and above the target when releasing
    assert g[1] < 0.02 < 0.06 < g[0] and g[3] > 0.04  # closes on the fork, reopens on release
    path = np.linalg.norm(np.diff(traj.at(np.linspace(0, ph["end"], 200))[0], axis=0), axis=1).sum()
    assert 0.4 < path < 2.0  # meters, roughly EgoSPT's scale


def test_truth_sidecar(tiny_root: Path) -> None:
    truth = read_truth(tiny_root)
    assert truth["scale"] == "tiny" and truth["seed"] == 0
    assert len(truth["episodes"]) == 18
    for key, t in truth["episodes"].items():
        assert key.split("/")[1] == f"put_{t['object_id']}_to_{t['target_id']}"
        steps = t["phase_steps"]
        assert steps["pregrasp_start"] <= steps["grasp_onset"] <= steps["transport_start"] <= steps["placement_start"]


def test_scale_counts() -> None:
    full = Counter(p.scene for p in plan_episodes("full", 0))
    assert dict(full) == FULL_EPISODES
    small = Counter(p.scene for p in plan_episodes("small", 0))
    assert dict(small) == {"scene1": 94, "scene2": 92, "scene3": 100}
    assert len({p.subscene for p in plan_episodes("full", 0) if p.scene == "scene3"}) == 22
    assert plan_episodes("small", 0) == plan_episodes("small", 0)
    assert plan_episodes("small", 0) != plan_episodes("small", 1)


def test_cli_refuses_existing_and_bad_resolution(tmp_path: Path) -> None:
    (tmp_path / "x").mkdir()
    r = CliRunner().invoke(main, ["synth", str(tmp_path / "x")])
    assert r.exit_code == 2 and "already exists" in r.output and "--force" in r.output
    r = CliRunner().invoke(main, ["synth", str(tmp_path / "y"), "--width", "33"])
    assert r.exit_code == 2 and "multiple of 128" in r.output
    assert not (tmp_path / "y").exists()


def test_fingers_open_with_the_gripper() -> None:
    from spvtp_bench.synth.render import Renderer
    from spvtp_bench.synth.trajectory import rotation_ypr

    r = Renderer(160, 90)
    R = rotation_ypr(np.array(0.0), np.radians(np.array(50.0)), np.array(0.0))
    c = np.array([0.0, 0.3, -0.3])
    dark = lambda img: (img.max(axis=-1) < 90) & (np.ptp(img.astype(int), axis=-1) < 12)  # noqa: E731
    open_, closed = dark(r.render(R, c, [], 0.08)), dark(r.render(R, c, [], 0.01))
    cols_open = np.flatnonzero(open_[-5])  # a row near the bottom of the image
    cols_closed = np.flatnonzero(closed[-5])
    gap = lambda cols: np.diff(cols).max()  # noqa: E731
    assert len(cols_open) and len(cols_closed)
    assert gap(cols_open) > gap(cols_closed) + 3  # the fingers part when the gripper opens


def test_fork_travels_with_the_gripper(tiny_root: Path) -> None:
    from spvtp_bench.data.video import decode_frames
    from spvtp_bench.synth.render import FisheyeCamera
    from spvtp_bench.synth.trajectory import TIP_C

    truth = read_truth(tiny_root)
    key, t = sorted(truth["episodes"].items())[0]
    d = tiny_root / key.split("/")[0] / key.split("/")[1] / "recording_output_processed" / key.split("/")[2]
    cam = FisheyeCamera(truth["width"], truth["height"])
    u, v = cam.project_camera(TIP_C[None])[0].astype(int)
    pf = t["phase_frames"]
    carrying = np.arange(pf["transport_start"], pf["placement_start"])
    frames = decode_frames(d / "camera_1.mp4", np.concatenate([[0], carrying]), None)
    patch = frames[:, v - 3 : v + 4, u - 3 : u + 4].astype(int)
    silver = (patch.min(axis=-1) > 140) & (np.ptp(patch, axis=-1) < 30)
    held = silver[1:].mean(axis=(1, 2))
    assert np.mean(held > 0.1) > 0.8  # the fork sits between the finger tips while carried
    assert silver[0].mean() < held.mean()


def test_truth_has_defects_hesitations_and_contacts(tiny_root: Path) -> None:
    from spvtp_bench.synth.generator import GENERATOR_VERSION
    from spvtp_bench.synth.trajectory import DEFECT_P, HESITATION_P

    truth = read_truth(tiny_root)
    assert truth["generator_version"] == GENERATOR_VERSION == 4 and truth["frames"] == "rendered"
    for t in truth["episodes"].values():
        assert t["defect"] in (None, *DEFECT_P) and set(t["hesitations"]) <= set(HESITATION_P)
        f = t["phase_frames"]
        assert f["grasp_onset"] <= f["pick_contact"] <= f["closure_complete"]
        assert f["pick_contact"] < f["transport_apex"] < f["place_contact"]
        assert f["release_onset"] <= f["place_contact"] <= f["release_complete"]
        assert t["n_strided_steps"] >= 21  # every episode still yields samples


def test_small_scale_statistics_and_defect_rate() -> None:
    """Synthetic-small stays near EgoSPT's statistics (paper: 21.59 cm, 35.29 cm, 30.3 mm) with the realistic
    gripper; about 16% of its episodes carry a recording defect, and the short ones are the only short ones."""
    from spvtp_bench.geometry import actions_from_relative, relative_pose
    from spvtp_bench.synth.generator import SCALES, simulate_episode

    steps, trans, final, grip, defects = [], [], [], [], Counter()
    for plan in plan_episodes("small", 0):
        sim = simulate_episode(plan, 0, SCALES["small"])
        P, g = sim["pose_interp"][::3], sim["gripper_widths"][::3]
        t = np.arange(4, len(P) - 16)
        idx = t[:, None] + np.arange(1, 17)[None]
        a = actions_from_relative(relative_pose(P[t][:, None], P[idx]), g[idx])
        d = np.linalg.norm(a[..., :3], axis=-1)
        trans.append(d.ravel())
        final.append(d[:, -1])
        grip.append(a[..., 9].ravel())
        steps.append(len(P))
        defects[sim["truth"]["defect"]] += 1
        assert (len(P) < 28) == (sim["truth"]["defect"] == "short")
    assert 20.0 < 100 * np.concatenate(trans).mean() < 23.0
    assert 33.0 < 100 * np.concatenate(final).mean() < 37.5
    assert 28.0 < 1000 * np.concatenate(grip).mean() < 33.5
    assert 38.0 < np.mean(steps) < 41.5
    assert 0.10 < 1 - defects[None] / len(steps) < 0.20 and len(defects) == 5


@pytest.mark.parametrize("defect", ["short", "gripper_flat", "end_squeeze", "release_lost"])
def test_forced_defect_changes_only_the_defect(defect: str) -> None:
    from spvtp_bench.synth.generator import SCALES, simulate_episode

    plan = plan_episodes("tiny", 0)[0]
    clean = simulate_episode(plan, 0, SCALES["tiny"], defect=None)
    bad = simulate_episode(plan, 0, SCALES["tiny"], defect=defect)
    assert clean["truth"]["defect"] is None and bad["truth"]["defect"] == defect
    assert clean["truth"]["hesitations"] == bad["truth"]["hesitations"]
    g, gb = clean["gripper_widths"], bad["gripper_widths"]
    if defect == "gripper_flat":
        assert np.ptp(gb) < 0.3 * np.ptp(g) and np.array_equal(clean["pose_interp"], bad["pose_interp"])
    elif defect == "release_lost":
        tail = bad["valid_indices"] >= bad["truth"]["phase_frames"]["release_onset"] + 2
        assert np.ptp(gb[tail]) < 0.02 and np.ptp(g[tail]) > 0.03  # the reading froze; the gripper opened
    elif defect == "short":
        assert bad["truth"]["n_strided_steps"] < 28 <= clean["truth"]["n_strided_steps"]
    else:  # end_squeeze: shut at the end, below the fork-holding width
        assert np.median(gb[-5:]) < 0.004 < 0.026 < np.median(gb[len(gb) // 2 : len(gb) // 2 + 5])
