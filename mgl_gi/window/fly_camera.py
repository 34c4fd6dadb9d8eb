"""The viewer's fly camera (pure Python: unit-tested without a window), and a camera as TOML."""
from __future__ import annotations

import math

import numpy as np


def _unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64)
    n = np.linalg.norm(v)
    return v / n if n > 0 else v


class FlyCamera:
    """Yaw about the scene's up axis and pitch towards it; moves in the view's own frame.

    Starts at a `CameraState` (the scene's camera at frame 0) and gives one back per
    frame. `look_at` stays at the start's distance in front, so saved keys read naturally.
    """

    MAX_PITCH = math.radians(89.0)

    def __init__(self, state, speed: float):
        self.fov_y = state.fov_y
        self.up = _unit(state.up)
        self.position = np.asarray(state.position, dtype=np.float64)
        offset = np.asarray(state.look_at, dtype=np.float64) - self.position
        self.distance = float(np.linalg.norm(offset)) or 1.0
        forward = _unit(offset)
        horizontal = forward - np.dot(forward, self.up) * self.up
        if np.linalg.norm(horizontal) < 1e-9:          # looking straight along up: any horizontal axis
            horizontal = np.cross(self.up, [1.0, 0.0, 0.0])
            if np.linalg.norm(horizontal) < 1e-9:
                horizontal = np.cross(self.up, [0.0, 0.0, 1.0])
        self._e1 = _unit(horizontal)                     # yaw 0
        self._e2 = np.cross(self.up, self._e1)           # yaw +90 degrees: turning left
        self.yaw = 0.0
        self.pitch = float(np.clip(math.asin(float(np.clip(np.dot(forward, self.up), -1, 1))),
                                   -self.MAX_PITCH, self.MAX_PITCH))
        self.speed = float(speed)                        # metres per second

    @property
    def forward(self) -> np.ndarray:
        cp = math.cos(self.pitch)
        return (cp * (math.cos(self.yaw) * self._e1 + math.sin(self.yaw) * self._e2)
                + math.sin(self.pitch) * self.up)

    @property
    def right(self) -> np.ndarray:
        return _unit(np.cross(self.forward, self.up))

    def look(self, dx_radians: float, dy_radians: float) -> None:
        """Turn right by dx and up by dy (a mouse drag: right and up are positive)."""
        self.yaw -= dx_radians
        self.pitch = float(np.clip(self.pitch + dy_radians, -self.MAX_PITCH, self.MAX_PITCH))

    def move(self, forward: float, right: float, up: float, seconds: float) -> None:
        """Move along the view direction, its right and the scene's up (each -1..1, times speed)."""
        step = self.speed * seconds
        self.position = self.position + step * (forward * self.forward + right * self.right + up * self.up)

    def scale_speed(self, notches: float) -> None:
        self.speed = float(np.clip(self.speed * 1.25 ** notches, 1e-4, 1e4))

    def state(self):
        from ..scene.model import CameraState
        look_at = self.position + self.distance * self.forward
        return CameraState(tuple(map(float, self.position)), tuple(map(float, look_at)),
                           tuple(map(float, self.up)), float(self.fov_y))


def camera_key_toml(state, frame: int) -> str:
    """The camera as a scene file's `[[camera.keys]]` table (DESIGN.md's format)."""
    def vec(v):
        return "[" + ", ".join(f"{float(x):.6g}" for x in v) + "]"
    return (f"[[camera.keys]]\nframe = {int(frame)}\nposition = {vec(state.position)}\n"
            f"look_at = {vec(state.look_at)}\n")

