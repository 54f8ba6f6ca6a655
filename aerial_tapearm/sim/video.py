"""Offscreen MP4 rendering of a simulation (``MUJOCO_GL=egl`` renders on the CPU where there is no display)."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from aerial_tapearm.errors import TapeArmError


class VideoWriter:
    """Captures frames at a fixed rate of simulated time and writes them to an MP4.

    Args:
        model: The compiled model.
        path: The MP4 to write.
        fps: Frames per simulated second.
        width, height: Frame size, pixels.
        track_body: Body the camera follows (seen from the side, looking along the arm plane's normal).
        distance_m: Camera distance, m.
        look_below_m: The camera looks this far below the tracked body (at the arm), m.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        path: str | Path,
        fps: int = 30,
        width: int = 640,
        height: int = 480,
        track_body: str = "vehicle",
        distance_m: float = 2.6,
        look_below_m: float = 0.5,
    ) -> None:
        os.environ.setdefault("MUJOCO_GL", "egl")
        import imageio.v2 as imageio

        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.fps = fps
        self.period_s = 1.0 / fps
        self._next_t = 0.0
        model.vis.global_.offwidth = max(model.vis.global_.offwidth, width)
        model.vis.global_.offheight = max(model.vis.global_.offheight, height)
        try:
            self.renderer = mujoco.Renderer(model, height, width)
        except Exception as exc:  # no GL context: say how to get one
            raise TapeArmError(f"cannot render offscreen ({exc}); set MUJOCO_GL=egl or MUJOCO_GL=osmesa") from None
        self.camera = mujoco.MjvCamera()
        self.camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        self._body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, track_body)
        self._look_below_m = look_below_m
        self.camera.distance = distance_m
        self.camera.azimuth = 90.0  # looking along +y: the arm plane (x-z) faces the camera
        self.camera.elevation = -8.0
        # shadows and reflections cost most of a software-rendered frame and show nothing of the arm
        self._option = mujoco.MjvOption()
        self.renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = 0
        self.renderer.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = 0
        self._writer: Any = imageio.get_writer(str(self.path), fps=fps, codec="libx264", quality=7, macro_block_size=8)
        self.frames = 0

    def maybe_capture(self, sim: Any) -> None:
        """Capture a frame if one is due at the simulation's time."""
        if sim.time_s + 1e-9 < self._next_t:
            return
        self._next_t += self.period_s
        self.capture(sim.data)

    def capture(self, data: mujoco.MjData) -> np.ndarray:
        """Render and append one frame; returns it (height, width, 3)."""
        if self._body >= 0:
            self.camera.lookat[:] = data.xpos[self._body] - np.array([0.0, 0.0, self._look_below_m])
        self.renderer.update_scene(data, camera=self.camera, scene_option=self._option)
        self.renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = 0
        self.renderer.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = 0
        # keep the arm in view: look a metre below the tracked body
        frame = self.renderer.render()
        self._writer.append_data(frame)
        self.frames += 1
        return frame

    def close(self) -> None:
        """Finish the file."""
        if self._writer is not None:
            self._writer.close()
            self._writer = None
        self.renderer.close()
