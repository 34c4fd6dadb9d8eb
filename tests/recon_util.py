"""Helpers of the reconstruction tests: run a pipeline pass by pass, snapshot buffers, inject inputs."""
from __future__ import annotations

import numpy as np

from mgl_gi.passes.base import FrameSettings
from mgl_gi.pipeline import Pipeline
from mgl_gi.scene.gpu import pack_scene


def make_pipeline(scene, ctx, width=64, height=36, params=None, denoise="rnlm", frame_jitter=False) -> Pipeline:
    settings = FrameSettings(width, height, 1, scene.render.bounces, 0, False, denoise, frame_jitter=frame_jitter)
    return Pipeline(scene, settings, ctx, params)


def render(pipe: Pipeline, frame: int, inject=None) -> None:
    """One whole frame; `inject(pipe)` runs right after the path tracer (to replace its outputs)."""
    fc = pipe.frame_context(frame)
    for p in pipe.passes:
        p.run(fc)
        if p.name == "pathtrace" and inject is not None:
            inject(pipe)
    pipe.ctx.finish()


def run_until(pipe: Pipeline, frame: int, stop: str):
    """Runs the frame's passes before `stop`; returns (frame context, the pass named stop)."""
    fc = pipe.frame_context(frame)
    for p in pipe.passes:
        if p.name == stop:
            return fc, p
        p.run(fc)
    raise KeyError(f"pass {stop} is not in {pipe.pass_names}")


def snapshot(pipe: Pipeline, names) -> dict:
    return {n: pipe.read(n).astype(np.float64) for n in names}


def velocities(scene, frame) -> np.ndarray:
    return pack_scene(scene, frame).objects["velocity"][:, :3].astype(np.float64)


def close_fraction(a, b, rtol, atol) -> float:
    """Fraction of pixels whose every channel satisfies |a - b| <= atol + rtol |b|."""
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    ok = np.abs(a - b) <= atol + rtol * np.abs(b)
    if ok.ndim == 3:
        ok = ok.all(axis=-1)
    return float(ok.mean())
