"""Closed-loop rollouts: a predictor drives the twin of each validation episode until the fork is placed.

For each validation episode and seed: the world starts as the episode does; the demonstration's first K strided
steps (the history length) are executed as recorded (the warm-up), then the predictor takes over. Every
``replan_every``-th step it receives the batch the harness would build at that pose (the first frame with the
variant's prompts, the frame rendered where the gripper now is, the K executed actions relative to the current
pose, the prompts under ``condition``, the executed state) and the world executes the first ``replan_every``
actions of its chunk, each relative to the pose where the chunk was predicted. The rollout ends when a fork is
released into a receptacle (a success when it is the task's fork in the task's receptacle) or at the time limit,
``TIME_LIMIT_FACTOR`` times the demonstration's strided steps (the demonstration itself, warm-up included).

The predictor's lifecycle is the harness's: ``setup`` once per run context, ``reset(seed)`` before every episode
(so an episode's rollout does not depend on the others, their order, or a resume), ``predict`` per chunk, every
output checked as ``predict`` checks it (a non-finite chunk is refused naming the episode and step).
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..data.config import SampleConfig
from ..data.episodes import Episode
from ..data.samples import sample_id
from ..errors import ConfigError
from ..geometry import actions_from_relative, pose_from_action, relative_pose
from ..harness.api import SampleBatch, check_output, predict_batch, reset_predictor
from ..harness.first_frame import FirstFrames
from ..harness.prompts import PromptConditioner, check_condition, check_variant, coordinate_prompts
from ..io import stable_int
from ..synth.render import Renderer
from .twin import SyntheticTwin
from .world import TABLE, World

#: actions executed of each predicted chunk before the next prediction (16: whole chunks)
REPLAN_EVERY = 8
#: a rollout lasts at most this many times its demonstration's strided steps: room to hesitate and correct, not to
#: wander until a fork lands somewhere by chance
TIME_LIMIT_FACTOR = 2.0
#: how a rollout that is not a success ends: nothing grasped; a distractor fork placed; the task's fork placed in
#: another receptacle; the fork last dropped on the table; still holding, or nothing placed, at the time limit
FAILURES = ("no_grasp", "wrong_object", "wrong_target", "dropped", "timeout")


@dataclass(frozen=True)
class RolloutSpec:
    """What a closed-loop run does (the rollout counterpart of ``harness.runner.RunSpec``).

    Attributes:
        data_root: a synthetic EgoSPT root (``synth_truth.json`` beside its videos).
        manifest: the ``SplitManifest``; its validation episodes are rolled out.
        variant / condition: the prompt variant and condition, as for ``predict``.
        seeds: one rollout per episode and seed.
        config: the sample settings (H, K, stride, image size, resize).
        replan_every: actions executed per chunk, 1 .. H.
        time_limit_factor: the time limit as a multiple of the demonstration's strided steps (> 0).
        max_steps: a fixed time limit in strided steps instead (>= K + 1), or None.
        start_offset_m: move the pose at the hand-over by this distance (m) in a seeded random direction.
        limit: only the first N validation episodes (in manifest order), or None.
        cache_dir: the frame cache for the first frames (None decodes directly).
    """

    data_root: str
    manifest: Any
    variant: str = "vision_bbox_and_bbox"
    condition: str = "correct"
    seeds: tuple[int, ...] = (0,)
    config: SampleConfig = field(default_factory=SampleConfig)
    replan_every: int = REPLAN_EVERY
    time_limit_factor: float = TIME_LIMIT_FACTOR
    max_steps: int | None = None
    start_offset_m: float = 0.0
    limit: int | None = None
    cache_dir: str | None = None
    predictor_options: dict[str, Any] = field(default_factory=dict)

    def check(self) -> RolloutSpec:
        """The spec, checked; ``ConfigError`` says which option is wrong and what it takes."""
        from ..harness.runner import MAX_SEED

        check_variant(self.variant)
        check_condition(self.condition)
        H, K = self.config.horizon, self.config.history
        if not 1 <= self.replan_every <= H:
            raise ConfigError(f"--replan-every {self.replan_every} is outside 1 .. {H} (the chunk's length)",
                              fix=f"pass 1 to {H} ({REPLAN_EVERY} by default, {H} executes whole chunks)")
        if not (math.isfinite(self.time_limit_factor) and self.time_limit_factor > 0):
            raise ConfigError(f"--time-limit {self.time_limit_factor} is not a positive number",
                              fix=f"pass a multiple of the demonstration's length, e.g. {TIME_LIMIT_FACTOR}")
        if self.max_steps is not None and self.max_steps < K + 1:
            raise ConfigError(f"--max-steps {self.max_steps} leaves no step after the {K}-step warm-up",
                              fix=f"pass at least {K + 1}, or leave it out (the time limit then follows each "
                                  "demonstration)")
        if not (math.isfinite(self.start_offset_m) and 0.0 <= self.start_offset_m <= 0.5):
            raise ConfigError(f"--perturb-start {self.start_offset_m} m is outside 0 .. 0.5",
                              fix="pass a distance in meters, e.g. 0.03")
        if not self.seeds:
            raise ConfigError("no --seed given", fix="pass --seed S (repeatable)")
        bad = [s for s in self.seeds if not 0 <= s <= MAX_SEED]
        if bad:
            raise ConfigError(f"seed {bad[0]} is outside 0 .. {MAX_SEED}", fix="pass a seed in that range")
        if len(set(self.seeds)) != len(self.seeds):
            raise ConfigError("--seed repeats a seed", fix="name each seed once")
        if self.limit is not None and self.limit < 1:
            raise ConfigError(f"--limit {self.limit} is below 1", fix="pass at least 1, or leave it out")
        return self


@dataclass
class EpisodeSetting:
    """What every rollout of one run shares: the validation data, the twin, prompts, first frames, renderer."""

    spec: RolloutSpec
    ds: Any
    twin: SyntheticTwin
    protocol_id: str
    renderer: Renderer
    first_frames: FirstFrames
    boxes: dict[str, Any]

    def conditioner(self, seed: int) -> PromptConditioner:
        return PromptConditioner(self.boxes, self.protocol_id, seed)


def _start_offset(spec: RolloutSpec, key: str, seed: int) -> np.ndarray:
    """(3,) the hand-over perturbation (m): ``start_offset_m`` along a direction drawn from (seed, episode)."""
    if spec.start_offset_m == 0.0:
        return np.zeros(3)
    rng = np.random.default_rng(stable_int("closed-loop-start", key, seed))
    d = rng.normal(size=3)
    return spec.start_offset_m * d / np.linalg.norm(d)


@dataclass
class Trace:
    """The executed steps of one rollout: world poses (N, 4, 4) and commanded widths (N,)."""

    poses: list[np.ndarray] = field(default_factory=list)
    widths: list[float] = field(default_factory=list)

    def history(self, t: int, K: int) -> np.ndarray:
        """(K, 10) the executed actions of steps t-K .. t-1 relative to the pose at t."""
        if K == 0:
            return np.zeros((0, 10))
        T = np.stack(self.poses[t - K : t])
        return actions_from_relative(relative_pose(self.poses[t][None], T), np.asarray(self.widths[t - K : t]))

    def state(self, t: int) -> np.ndarray:
        """(10,) the executed pose of step t in the frame of step 0, with the width at t."""
        return actions_from_relative(relative_pose(self.poses[0], self.poses[t]), np.asarray(self.widths[t]))


def rollout_episode(predictor: Any, setting: EpisodeSetting, ep_i: int, seed: int,
                    on_frame: Callable[[int, np.ndarray, np.ndarray, np.ndarray | None], None] | None = None) -> dict[str, Any]:
    """One rollout of validation episode ``ep_i`` at ``seed``; its record (a row of ``rollouts.parquet``).

    ``on_frame(step, source frame, world pose, chunk or None)`` sees every step's rendered frame (for the video),
    with the chunk predicted there; without it only the frames the predictor sees are rendered.
    """
    spec, ds = setting.spec, setting.ds
    cfg: SampleConfig = ds.config
    ep: Episode = ds.episodes[ep_i]
    key = str(ep.key)
    world, _ = setting.twin.world(ep)
    K, k = cfg.history, spec.replan_every
    demo_T, demo_g = ep.strided_poses, ep.strided_gripper_m
    M = len(demo_T)
    limit = spec.max_steps if spec.max_steps is not None else max(K + 1, math.ceil(spec.time_limit_factor * M))
    conditioner = setting.conditioner(seed)
    reset_predictor(predictor, seed)
    trace = Trace()
    for i in range(K + 1):  # the warm-up: the demonstration's first K steps, and the pose it hands over at
        T = np.array(demo_T[i], dtype=np.float64)
        if i == K:
            T[:3, 3] += _start_offset(spec, key, seed)
        trace.poses.append(T)
        trace.widths.append(float(demo_g[i]))
        world.step(T, float(demo_g[i]))
        if on_frame is not None and i < K:
            on_frame(i, world.render(setting.renderer), T, None)
    t = K
    chunk, targets, at = np.zeros((0, 10)), np.zeros((0, 4, 4)), K
    calls = 0
    while t < limit - 1 and world.placed is None:
        if (t - K) % k == 0:
            frame = world.render(setting.renderer)
            chunk = _predict(predictor, setting, ep_i, t, trace, conditioner, frame, world)
            targets, at = trace.poses[t] @ pose_from_action(chunk[:k]), t  # each relative to the pose at t
            calls += 1
            if on_frame is not None:
                on_frame(t, frame, trace.poses[t], chunk)
        elif on_frame is not None:
            on_frame(t, world.render(setting.renderer), trace.poses[t], None)
        T, width = targets[t - at], float(chunk[t - at, 9])
        trace.poses.append(T)
        trace.widths.append(width)
        world.step(T, width)
        t += 1
    return _record(world, trace, ep, seed, calls, limit)


def _predict(predictor: Any, setting: EpisodeSetting, ep_i: int, t: int, trace: Trace,
             conditioner: PromptConditioner, frame: np.ndarray, world: World) -> np.ndarray:
    """The (H, 10) chunk the predictor returns at step t, checked. An oracle (``wants_world``) is handed the
    world's state first."""
    from ..data.video import resize_rgb

    spec, ds = setting.spec, setting.ds
    cfg: SampleConfig = ds.config
    ep = ds.episodes[ep_i]
    key = str(ep.key)
    sid = sample_id(key, t)
    p = conditioner.prompts(spec.condition, sid, key)
    first, src = setting.first_frames.get(ep_i, p)
    po, pt, mask = coordinate_prompts(spec.variant, [p])
    batch = SampleBatch(
        sample_ids=[sid], variant=spec.variant, first_frame=first[None],
        current_frame=resize_rgb(frame, cfg.image_size, cfg.resize)[None],
        history=trace.history(t, cfg.history)[None].astype(np.float32), prompt_object=po, prompt_target=pt,
        prompt_mask=mask, condition=spec.condition,
        first_frame_source=[src] if src is not None else None, state=trace.state(t)[None],
    )
    if getattr(predictor, "wants_world", False) is True:
        predictor.observe_world(world.snapshot())
    out = check_output(predict_batch(predictor, batch), batch, cfg.horizon)
    return out[0]


def _record(world: World, trace: Trace, ep: Episode, seed: int, calls: int, limit: int) -> dict[str, Any]:
    """The row of one finished rollout."""
    step_s = ep.stride / float(ep.video.fps)
    grasps = [e for e in world.events if e.kind == "grasp"]
    placed = world.placed
    task_grasp = next((e for e in grasps if e.fork == world.object_id), None)
    success = placed is not None and placed.fork == world.object_id and placed.onto == world.target_id
    if success:
        failure = ""
    elif placed is not None:
        failure = "wrong_object" if placed.fork != world.object_id else "wrong_target"
    elif not grasps:
        failure = "no_grasp"
    elif world.held is None and world.forks[world.object_id].resting_on == TABLE and task_grasp is not None:
        failure = "dropped"
    else:
        failure = "timeout"
    fork = world.forks[world.object_id]
    target = world.receptacles[world.target_id]
    P = np.stack(trace.poses)
    return {
        "episode": str(ep.key), "scene": ep.key.scene, "seed": int(seed), "success": bool(success),
        "failure": failure, "grasped_fork": grasps[0].fork if grasps else "",
        "grasped_task_fork": task_grasp is not None,
        "placed_receptacle": placed.onto if placed is not None else "",
        "placed_fork": placed.fork if placed is not None else "",
        "steps": len(trace.poses), "time_limit_steps": int(limit), "predict_calls": int(calls),
        "time_to_grasp_s": task_grasp.step * step_s if task_grasp is not None else float("nan"),
        "time_to_place_s": placed.step * step_s if placed is not None else float("nan"),
        "final_distance_m": float(math.hypot(fork.x - target.x, fork.z - target.z)),
        "events": json.dumps([vars(e) for e in world.events], separators=(",", ":")),
        "executed_xyz_m": P[:, :3, 3].reshape(-1).tolist(), "executed_width_m": [float(w) for w in trace.widths],
    }


def summarize(rows: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Rates over episodes per seed, then mean and sample std (ddof 1) over seeds, overall and per scene.

    Rates: ``success``; ``grasp`` (the task's fork grasped at some point); ``wrong_object``, ``wrong_target``,
    ``dropped``, ``no_grasp`` and ``timeout`` (how the other rollouts ended).
    """
    def rates(rs: list[dict[str, Any]]) -> dict[str, float]:
        n = len(rs)
        out = {"success": sum(r["success"] for r in rs) / n, "grasp": sum(r["grasped_task_fork"] for r in rs) / n}
        for f in FAILURES:
            out[f] = sum(r["failure"] == f for r in rs) / n
        return out

    def over_seeds(rs: list[dict[str, Any]]) -> dict[str, Any]:
        seeds = sorted({r["seed"] for r in rs})
        per = {s: rates([r for r in rs if r["seed"] == s]) for s in seeds}
        keys = list(next(iter(per.values())))
        mean = {m: float(np.mean([per[s][m] for s in seeds])) for m in keys}
        std = {m: float(np.std([per[s][m] for s in seeds], ddof=1)) if len(seeds) > 1 else None for m in keys}
        return {"n_episodes": len({r["episode"] for r in rs}), "seeds": seeds, "rates": mean, "rates_std": std,
                "per_seed": {str(s): v for s, v in per.items()}}

    scenes = sorted({r["scene"] for r in rows})
    return {"all": over_seeds(list(rows)), "scenes": {s: over_seeds([r for r in rows if r["scene"] == s])
                                                     for s in scenes}}


def open_setting(spec: RolloutSpec) -> EpisodeSetting:
    """The validation data (with frames), its twin and protocol id, and what the rollouts of ``spec`` share.

    Raises:
        ConfigError: the data root is not synthetic (see ``SyntheticTwin``).
    """
    from ..data.dataset import EgoSPTDataset
    from ..submission import dataset_protocol_id

    twin = SyntheticTwin(spec.data_root)  # first: a real root is refused before any video is read
    ds = EgoSPTDataset(spec.data_root, manifest=spec.manifest, split="val", config=spec.config,
                       cache_dir=spec.cache_dir)
    pid = dataset_protocol_id(ds)
    boxes = {str(e.key): e.annotation.normalised() for e in ds.episodes}
    return EpisodeSetting(spec=spec, ds=ds, twin=twin, protocol_id=pid,
                          renderer=Renderer(twin.scale.width, twin.scale.height),
                          first_frames=FirstFrames(ds, spec.variant), boxes=boxes)


def lifecycle_check(predictor: Any, setting: EpisodeSetting, seed: int = 0) -> tuple[bool, str]:
    """Does an episode's rollout stay the same after the predictor has driven another? (``conformance
    --closed-loop``: the lifecycle's promise that ``reset(seed)`` leaves outputs independent of anything predicted
    before it, checked in the loop.) The predictor must be set up. Returns (ok, what was compared)."""
    n = len(setting.ds.episodes)
    first = rollout_episode(predictor, setting, 0, seed)
    if n > 1:
        rollout_episode(predictor, setting, n - 1, seed)
    again = rollout_episode(predictor, setting, 0, seed)
    same = json.dumps(first, sort_keys=True) == json.dumps(again, sort_keys=True)
    where = f"episode {first['episode']}"
    if same:
        return True, f"{where} rolled out twice, another between: the same {first['steps']} steps"
    return False, (f"{where} rolled out again after {'another episode' if n > 1 else 'itself'} gives another "
                   f"rollout ({first['steps']} vs {again['steps']} steps, success {first['success']} vs "
                   f"{again['success']})")
