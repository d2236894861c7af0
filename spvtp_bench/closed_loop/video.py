"""A rollout as a person watches it: every step's frame from the gripper camera, the last predicted chunk drawn
on it (the finger-tip point of each future pose, projected with the camera; near steps bright, far ones dim)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ..geometry import pose_from_action
from ..synth.render import FisheyeCamera
from ..synth.trajectory import TIP_C

#: frames per second of a rollout video: the strided steps' rate
VIDEO_FPS = 10
#: the chunk's colour at its first and last action (RGB)
NEAR_RGB, FAR_RGB = np.array([255, 230, 40]), np.array([230, 40, 200])


class RolloutVideo:
    """Write one rollout's MP4 (H.264) to ``path``, atomically: ``frame(...)`` per step, then ``close()``."""

    def __init__(self, path: Path, cam: FisheyeCamera, replan_every: int) -> None:
        import av

        self.path, self.cam, self.replan_every = Path(path), cam, replan_every
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.tmp = self.path.with_name(f".{self.path.name}.partial")
        self.container = av.open(str(self.tmp), "w", format="mp4")
        self.stream = self.container.add_stream("libx264", rate=VIDEO_FPS,
                                                options={"crf": "20", "preset": "medium", "threads": "1"})
        self.stream.width, self.stream.height, self.stream.pix_fmt = cam.width, cam.height, "yuv420p"
        self.tips_w: np.ndarray | None = None  # (H, 3) finger-tip points of the last chunk, world frame
        self.done = False

    def frame(self, step: int, rgb: np.ndarray, pose_w: np.ndarray, chunk: np.ndarray | None) -> None:
        """Add step ``step``'s frame (H, W, 3) seen from ``pose_w`` (4, 4); ``chunk`` (H, 10) when predicted there."""
        import av

        if chunk is not None:
            T = pose_w @ pose_from_action(chunk)
            self.tips_w = T[:, :3, 3] + np.einsum("j,hkj->hk", TIP_C, T[:, :3, :3])
        img = np.array(rgb, copy=True)
        if self.tips_w is not None:
            self._draw(img, pose_w)
        for packet in self.stream.encode(av.VideoFrame.from_ndarray(img, format="rgb24")):
            self.container.mux(packet)

    def _draw(self, img: np.ndarray, pose_w: np.ndarray) -> None:
        assert self.tips_w is not None
        uv = self.cam.project_world(self.tips_w, pose_w[:3, :3], pose_w[:3, 3])
        n = len(uv)
        for h, (u, v) in enumerate(uv):
            if not (np.isfinite(u) and np.isfinite(v)):
                continue
            x, y = int(round(float(u))), int(round(float(v)))
            c = (NEAR_RGB + (FAR_RGB - NEAR_RGB) * (h / max(n - 1, 1))).astype(np.uint8)
            y0, y1, x0, x1 = max(y - 1, 0), min(y + 2, img.shape[0]), max(x - 1, 0), min(x + 2, img.shape[1])
            if y0 < y1 and x0 < x1:
                img[y0:y1, x0:x1] = c

    def close(self) -> None:
        """Finish the file and move it into place (a failed rollout leaves no video behind)."""
        import os

        if self.done:
            return
        self.done = True
        for packet in self.stream.encode():
            self.container.mux(packet)
        self.container.close()
        os.replace(self.tmp, self.path)

    def abandon(self) -> Any:
        self.done = True
        try:
            self.container.close()
        finally:
            self.tmp.unlink(missing_ok=True)
