"""Write a synthetic EgoSPT data root in the exact processed layout.

``<out>/annotations_merged.json``, ``<out>/<scene>/<task>/recording_output_processed/<episode>/`` with
``camera_1.mp4`` and the zarr arrays ``valid_indices``, ``pose_interp``, ``gripper_widths``, plus a sidecar
``<out>/synth_truth.json`` with per-episode truth (object and target ids, subscene, recording defect and
hesitations, true phase boundaries, contacts and transport apex in seconds, raw frames and strided steps) that
the loader ignores. Same seed and scale give the same bytes. ``simulate_episode`` gives an episode's arrays
and truth without rendering (what the phase benchmarks use).
"""

from __future__ import annotations

import json
import math
import os
import shutil
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .. import __version__
from ..data.config import SampleConfig
from ..data.episodes import Episode, EpisodeIndex, Problem, episode_from_parts
from ..data.layout import Annotation, EpisodeKey
from ..data.video import VideoInfo
from ..data.writer import write_episode
from ..errors import ConfigError
from ..io import dumps_pretty, stable_int
from . import fmath as fm
from .render import FisheyeCamera, Primitive, Renderer, vecmat
from .scene import (
    FORK_HEIGHT_M,
    FORKS,
    N_SUBSCENES,
    SCENES,
    TASKS,
    Layout,
    Placed,
    clutter_primitives,
    fork_primitives,
    parse_task,
    receptacle_primitives,
    scene_layout,
)
from .trajectory import TrajectoryPlan, plan_trajectory

FPS = 30
TRUTH_FILE = "synth_truth.json"
#: 4: trigonometry from `fmath` (the same bits on every CPU); 3 and older used numpy's, whose last bits vary by CPU
GENERATOR_VERSION = 4
#: the paper's per-scene episode counts (full EgoSPT)
FULL_EPISODES = {"scene1": 931, "scene2": 919, "scene3": 991}


@dataclass(frozen=True)
class Scale:
    """How big a synthetic dataset is."""

    name: str
    episodes_per_scene: dict[str, int]
    n_tasks: int | None  # None: all 45 tasks
    width: int
    height: int
    time_scale: float


SCALES = {
    "tiny": Scale("tiny", {"scene1": 6, "scene2": 6, "scene3": 6}, 3, 128, 72, 0.6),
    "small": Scale("small", {s: math.ceil(n / 10) for s, n in FULL_EPISODES.items()}, None, 256, 144, 0.64),
    "full": Scale("full", dict(FULL_EPISODES), None, 1024, 576, 1.0),
}


def resolve_scale(scale: str, width: int | None = None, height: int | None = None) -> Scale:
    """The scale's settings with the video size overridden (``--width``/``--height``), checked."""
    if scale not in SCALES:
        raise ConfigError(f"unknown scale {scale!r}", fix=f"use one of {', '.join(SCALES)}")
    sc = SCALES[scale]
    if width or height:
        w, h = width or sc.width, height or sc.height
        if w % 128 or h % 2 or h < 32:
            raise ConfigError(f"resolution {w}x{h}: the width must be a multiple of 128 and the height even (>= 32)",
                              fix="e.g. --width 1920 --height 1080 (other widths break byte-reproducible encoding)")
        sc = Scale(sc.name, sc.episodes_per_scene, sc.n_tasks, w, h, sc.time_scale)
    return sc


@dataclass(frozen=True)
class EpisodePlan:
    """One episode to generate."""

    scene: str
    task: str
    episode: str
    subscene: int

    @property
    def key(self) -> str:
        return f"{self.scene}/{self.task}/{self.episode}"


def plan_episodes(scale: str, seed: int) -> list[EpisodePlan]:
    """Every episode of a synthetic dataset (cheap: no rendering). Per-scene counts follow the scale."""
    if scale not in SCALES:
        raise ConfigError(f"unknown scale {scale!r}", fix=f"use one of {', '.join(SCALES)}")
    sc = SCALES[scale]
    plans: list[EpisodePlan] = []
    for scene in SCENES:
        rng = np.random.default_rng(np.random.SeedSequence([seed, stable_int("tasks", scene) % 2**63]))
        tasks = list(TASKS)
        if sc.n_tasks is not None:
            tasks = sorted(tasks[i] for i in rng.choice(len(TASKS), size=sc.n_tasks, replace=False))
        n = sc.episodes_per_scene[scene]
        per = np.full(len(tasks), n // len(tasks))
        per[rng.choice(len(tasks), size=n % len(tasks), replace=False)] += 1
        for ti, (task, count) in enumerate(zip(tasks, per)):
            for j in range(int(count)):
                sub = (j * 7 + ti) % N_SUBSCENES if scene == "scene3" else 0
                plans.append(EpisodePlan(scene, task, f"episode_{j:03d}", sub))
    return plans


def _static_primitives(layout: Layout, skip: str | None) -> list[Primitive]:
    prims: list[Primitive] = []
    for pl, hl, hw, h, color in layout.clutter:
        prims += clutter_primitives(pl, hl, hw, h, color)
    for name, pl in layout.objects.items():
        if name == skip:
            continue
        if name.startswith("fork"):
            prims += fork_primitives(pl, index=FORKS.index(name))
        else:
            prims += receptacle_primitives(pl)
    return prims


def _box_px(prims: list[Primitive], R: np.ndarray, c: np.ndarray, cam: FisheyeCamera) -> list[float]:
    """Pixel box of the primitives' outlines at their heights and at the table (height 0), clipped."""
    pts = [p.outline(24) for p in prims]
    pts += [np.concatenate([q[:, :1], np.zeros_like(q[:, :1]), q[:, 2:]], 1) for q in pts]
    uv = cam.project_world(np.concatenate(pts), R, c)
    W, H = cam.width, cam.height
    x1, y1 = np.clip(uv.min(0), 0, [W, H])
    x2, y2 = np.clip(uv.max(0), 0, [W, H])
    return [round(float(v), 1) for v in (x1, y1, x2, y2)]


def simulate_episode(plan: EpisodePlan, seed: int, scale: Scale, defect: str | None | bool = True) -> dict[str, Any]:
    """Everything of one episode but its frames: layout, trajectory, recorded arrays and truth (cheap).

    ``defect`` forces a recording defect (see ``trajectory.DEFECT_P``) for tests; the default draws one.
    """
    rng = np.random.default_rng(np.random.SeedSequence([seed, stable_int("episode", plan.key) % 2**63]))
    layout = scene_layout(plan.scene, plan.subscene, seed, rng)
    obj, tgt = parse_task(plan.task)
    traj: TrajectoryPlan = plan_trajectory(layout, obj, tgt, rng, scale.time_scale, defect=defect)
    n_track = int(math.floor(traj.duration_s * FPS))
    n_video = n_track + int(rng.integers(2, 7))
    times = np.arange(n_video) / FPS
    pos, R, g = traj.at(times)
    recorded = traj.sensor.record(times, g, rng)
    start = int(rng.integers(1, 5))
    cand = np.arange(start, n_track)
    keep = rng.random(len(cand)) > 0.02
    keep[0] = True
    valid = cand[keep].astype(np.int64)

    ph = traj.phase_times_s()
    i_pick = min(int(round(ph["pick_contact"] * FPS)), n_video - 1)
    i_place = min(int(round(ph["place_contact"] * FPS)), n_video - 1)
    apex = i_pick + int(np.argmax(pos[i_pick : i_place + 1, 1]))
    to_frame = {k: int(round(v * FPS)) for k, v in ph.items()}
    to_frame["transport_apex"] = apex
    strided = valid[::3]
    poses = np.tile(np.eye(4), (len(valid), 1, 1))
    poses[:, :3, :3] = R[valid]
    poses[:, :3, 3] = pos[valid]
    return {
        "layout": layout, "traj": traj, "times": times, "pos": pos, "R": R, "g": g, "phase_times_s": ph,
        "valid_indices": valid, "pose_interp": poses, "gripper_widths": recorded[valid].astype(np.float64),
        "truth": {
            "object_id": obj,
            "target_id": tgt,
            "subscene": plan.subscene,
            "defect": traj.defect,
            "hesitations": list(traj.hesitations),
            "phase_times_s": {**{k: round(v, 6) for k, v in ph.items()}, "transport_apex": round(apex / FPS, 6)},
            "phase_frames": to_frame,
            "phase_steps": {k: int(np.searchsorted(strided, v)) for k, v in to_frame.items()},
            "n_video_frames": n_video,
            "n_strided_steps": len(strided),
        },
    }


def render_episode(plan: EpisodePlan, seed: int, scale: Scale, renderer: Renderer) -> dict[str, Any]:
    """Simulate and render one episode; returns frames, arrays, annotation and truth."""
    sim = simulate_episode(plan, seed, scale)
    layout, traj, times, pos, R, g = sim["layout"], sim["traj"], sim["times"], sim["pos"], sim["R"], sim["g"]
    obj = sim["truth"]["object_id"]
    n_video = len(times)
    ph = sim["phase_times_s"]
    attach_s, detach_s = ph["pick_contact"], ph["place_contact"]
    fork0 = layout.objects[obj]
    static = _static_primitives(layout, skip=obj)
    i_att = min(int(round(attach_s * FPS)), n_video - 1)
    offset_c = vecmat(np.array([fork0.x, FORK_HEIGHT_M, fork0.z]) - pos[i_att], R[i_att])
    dir_c = vecmat(np.array([fm.cos(fork0.yaw), 0.0, fm.sin(fork0.yaw)]), R[i_att])
    tx, tz = traj.target_xz
    # the fork before the pick and after the place does not move: built once (its trigonometry and outline too)
    on_table = static + fork_primitives(fork0, index=FORKS.index(obj))
    placed = static + fork_primitives(Placed(obj, tx, tz, fork0.yaw), height_m=traj.target_top_m + 0.003,
                                      index=FORKS.index(obj))
    frames = np.empty((n_video, scale.height, scale.width, 3), dtype=np.uint8)
    for i in range(n_video):
        if i < i_att:
            prims = on_table
        elif times[i] < detach_s:
            ctr = pos[i] + vecmat(offset_c, R[i].T)
            d = vecmat(dir_c, R[i].T)
            prims = static + fork_primitives(Placed(obj, ctr[0], ctr[2], float(fm.arctan2(d[2], d[0]))),
                                             height_m=float(ctr[1]), index=FORKS.index(obj))
        else:
            prims = placed
        frames[i] = renderer.render(R[i], pos[i], prims, float(g[i]))

    return {
        "frames": frames,
        "valid_indices": sim["valid_indices"],
        "pose_interp": sim["pose_interp"],
        "gripper_widths": sim["gripper_widths"],
        "annotation": episode_annotation(sim, scale, renderer.cam),
        "truth": sim["truth"],
    }


def episode_annotation(sim: dict[str, Any], scale: Scale, cam: FisheyeCamera) -> dict[str, Any]:
    """The ``annotations_merged.json`` entry (without ``video``) of a simulated episode: true boxes at frame 0."""
    layout, pos, R = sim["layout"], sim["pos"], sim["R"]
    obj, tgt = sim["truth"]["object_id"], sim["truth"]["target_id"]
    f0 = int(sim["valid_indices"][0])
    obj_prims = fork_primitives(layout.objects[obj], index=FORKS.index(obj))
    tgt_prims = receptacle_primitives(layout.objects[tgt])
    obj_box = _box_px(obj_prims, R[f0], pos[f0], cam)
    tgt_box = _box_px(tgt_prims, R[f0], pos[f0], cam)
    return {"object": obj_box, "target": tgt_box, "boxes": [obj_box, tgt_box],
            "image_size": {"width": scale.width, "height": scale.height}}


_RENDERERS: dict[tuple[int, int], Renderer] = {}
_CAMERAS: dict[tuple[int, int], FisheyeCamera] = {}


#: what the videos show: ``rendered`` (the scene, as seen by the gripper camera) or ``blank`` (a uniform gray,
#: every other file byte-identical: for pose-only work, such as the simple baselines on the paper-size protocol)
FRAMES = ("rendered", "blank")
BLANK_GRAY = 128


def _blank_episode(plan: EpisodePlan, seed: int, scale: Scale) -> dict[str, Any]:
    """``render_episode`` without rendering: the same arrays, annotation and truth, uniform gray frames."""
    sim = simulate_episode(plan, seed, scale)
    frames = np.full((len(sim["times"]), scale.height, scale.width, 3), BLANK_GRAY, dtype=np.uint8)
    size = (scale.width, scale.height)
    if size not in _CAMERAS:  # built once per process: its rays cost a few trigonometric passes per pixel
        _CAMERAS[size] = FisheyeCamera(*size)
    cam = _CAMERAS[size]
    return {"frames": frames, "valid_indices": sim["valid_indices"], "pose_interp": sim["pose_interp"],
            "gripper_widths": sim["gripper_widths"], "annotation": episode_annotation(sim, scale, cam),
            "truth": sim["truth"]}


def _write_one(job: tuple[EpisodePlan, int, Scale, str, str]) -> tuple[dict[str, Any], dict[str, Any]]:
    """Render and write one episode (runs in a worker process); returns its annotation and truth."""
    plan, seed, sc, tmp, frames = job
    if frames == "blank":
        ep = _blank_episode(plan, seed, sc)
    else:
        if (sc.width, sc.height) not in _RENDERERS:
            _RENDERERS[(sc.width, sc.height)] = Renderer(sc.width, sc.height)
        ep = render_episode(plan, seed, sc, _RENDERERS[(sc.width, sc.height)])
    key = EpisodeKey(plan.scene, plan.task, plan.episode)
    write_episode(tmp, key, ep["frames"], ep["valid_indices"], ep["pose_interp"], ep["gripper_widths"], FPS)
    return ep["annotation"], ep["truth"]


def generate(
    out: str | Path,
    scale: str = "tiny",
    seed: int = 0,
    force: bool = False,
    width: int | None = None,
    height: int | None = None,
    progress: Callable[[int, int], None] | None = None,
    workers: int = 1,
    frames: str = "rendered",
) -> Path:
    """Generate a synthetic EgoSPT root at ``out``; written in a temporary folder and renamed into place.

    Episodes are independent, so ``workers`` processes render them in parallel; the bytes written do not
    depend on the number of workers. ``frames="blank"`` writes uniform gray videos instead of rendering (see
    ``FRAMES``); every other file is the same, so is the ground truth and its protocol id.
    """
    out = Path(out)
    if out.exists():
        if not force:
            raise ConfigError(f"{out} already exists", where=str(out), fix="pass --force to replace it, or choose another folder")
    if frames not in FRAMES:
        raise ConfigError(f"unknown frames mode {frames!r}", fix=f"use one of {', '.join(FRAMES)}")
    if workers < 1:
        raise ConfigError(f"workers must be >= 1, got {workers}", fix="pass --workers 1 or more")
    plans = plan_episodes(scale, seed)
    sc = resolve_scale(scale, width, height)
    tmp = out.parent / f".{out.name}.partial-{os.getpid()}"
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir(parents=True)
    try:
        annotations: dict[str, Any] = {}
        truth: dict[str, Any] = {}
        jobs = [(plan, seed, sc, str(tmp), frames) for plan in plans]
        if workers == 1:
            results: Any = map(_write_one, jobs)
        else:
            from concurrent.futures import ProcessPoolExecutor

            pool = ProcessPoolExecutor(max_workers=workers)
            results = pool.map(_write_one, jobs, chunksize=2)
        try:
            for n, (plan, (annotation, ep_truth)) in enumerate(zip(plans, results)):
                key = EpisodeKey(plan.scene, plan.task, plan.episode)
                # keyed by the relative video path, as the real annotation tool writes it
                annotations[key.rel_video] = {**annotation, "video": key.rel_video}
                truth[plan.key] = ep_truth
                if progress:
                    progress(n + 1, len(plans))
        finally:
            if workers > 1:
                pool.shutdown(cancel_futures=True)
        (tmp / "annotations_merged.json").write_text(dumps_pretty(annotations))
        meta = {"generator": "spvtp-bench synth", "generator_version": GENERATOR_VERSION, "tool_version": __version__,
                "scale": scale, "seed": seed, "width": sc.width, "height": sc.height, "fps": FPS, "frames": frames,
                "episodes": truth}
        (tmp / TRUTH_FILE).write_text(dumps_pretty(meta))
        if out.exists():
            shutil.rmtree(out)
        os.replace(tmp, out)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp)
    return out


def simulated_index(scale: str, seed: int, keys: list[str], cfg: SampleConfig, width: int | None = None,
                    height: int | None = None) -> EpisodeIndex:
    """The episodes ``keys`` of ``synth --scale scale --seed seed`` as the loader would read them, without video.

    Everything the loader keeps of an episode (arrays, annotation, the stream's size and frame count) is what
    ``generate`` writes, computed by the same functions without rendering a frame, and checked by the loader's
    own rules (``episode_from_parts``). ``spvtp-bench gt --synthetic`` builds a ground-truth bundle from it
    that is byte-identical to the bundle of the rendered data (``tests/synth/test_synth_gt.py``): the
    paper-size protocol in minutes instead of hours.
    """
    sc = resolve_scale(scale, width, height)
    plans = {p.key: p for p in plan_episodes(scale, seed)}
    unknown = sorted(set(keys) - set(plans))
    if unknown:
        raise ConfigError(f"{len(unknown)} episode(s) are not in synthetic {scale} seed {seed}, first {unknown[0]}",
                          fix="pass the manifest of this scale and data seed (protocols/synthetic-<scale>/)")
    cam = FisheyeCamera(sc.width, sc.height)
    root = Path(f"<synthetic {scale}, seed {seed}, {sc.width}x{sc.height}, no video>")
    episodes: list[Episode] = []
    problems: list[Problem] = []
    for key in sorted(EpisodeKey.parse(k) for k in keys):
        sim = simulate_episode(plans[str(key)], seed, sc)
        entry = json.loads(dumps_pretty(episode_annotation(sim, sc, cam)))  # as read back from the JSON file
        annotation = Annotation(key=key, raw_key=key.rel_video, object_box_px=tuple(entry["object"]),  # type: ignore[arg-type]
                                target_box_px=tuple(entry["target"]),  # type: ignore[arg-type]
                                image_width=sc.width, image_height=sc.height)
        info = VideoInfo(width=sc.width, height=sc.height, fps=float(FPS), n_frames=sim["truth"]["n_video_frames"])
        arrays = {"valid_indices": np.asarray(sim["valid_indices"], dtype=np.int64),
                  "pose_interp": np.asarray(sim["pose_interp"], dtype=np.float64),
                  "gripper_widths": np.asarray(sim["gripper_widths"], dtype=np.float64)}
        ep, probs = episode_from_parts(key, key.directory(root), annotation, info, arrays, cfg)
        problems += probs
        if ep is not None:
            episodes.append(ep)
    return EpisodeIndex(root=root, config=cfg, episodes=episodes, problems=problems, n_found=len(keys))


def read_truth(root: str | Path) -> dict[str, Any]:
    """The sidecar truth of a synthetic root."""
    return json.loads((Path(root) / TRUTH_FILE).read_text())
