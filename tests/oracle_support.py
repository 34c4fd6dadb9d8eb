"""Helpers shared by the oracle and physics tests: scenes, GL renders read back whole, agreement.

Not a test module. Scenes come from tests/scenes/ (or scenes/) and are varied with
dataclasses.replace, so every case states what it changes.
"""
from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

import mgl_gi
from mgl_gi.scene import model as m

from scenes import from_toml

TESTS = Path(__file__).resolve().parent
ROOT = TESTS.parent

GBUFFER = ("position", "normal", "depth", "albedo", "material", "motion", "object_id")
RADIANCE = ("diffuse", "specular", "emission", "radiance")


def scene(name: str) -> m.Scene:
    """tests/scenes/NAME.toml, else the shipped scenes/NAME.toml."""
    p = TESTS / "scenes" / f"{name}.toml"
    return mgl_gi.load_scene(p if p.is_file() else ROOT / "scenes" / f"{name}.toml")


def scene_from_toml(text: str) -> m.Scene:
    """A scene written inline in a test (tests/scenes.py from_toml)."""
    return from_toml(text)


def with_lights(s: m.Scene, *lights) -> m.Scene:
    return dataclasses.replace(s, lights=tuple(lights))


def with_sky(s: m.Scene, radiance) -> m.Scene:
    return dataclasses.replace(s, environment=m.Environment(tuple(map(float, radiance))))


def render_gl(ctx, s: m.Scene, width: int, height: int, bounces: int = 1, seed: int = 0, spp: int = 1,
              jitter: bool = False, frame: int = 0, **kw):
    """Renders one frame on the GL side; returns (renderer, every buffer it wrote, read back whole).

    Buffers keep their channel count; one-channel buffers come back as H x W."""
    kw.setdefault("denoise", "none")      # the path tracer's own estimate is what the oracles compute
    r = mgl_gi.Renderer(s, width=width, height=height, spp=spp, bounces=bounces, seed=seed, jitter=jitter,
                        ctx=ctx, **kw)
    r.render(frame)
    out = {}
    for name in r.pipeline.buffers.names():
        a = r.pipeline.read(name)
        out[name] = a[..., 0] if a.shape[-1] == 1 else a
    return r, out


def close_fraction(a, b, rel: float, abs_: float) -> float:
    """Fraction of pixels whose every channel has |a - b| <= rel |b| + abs."""
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    if a.ndim == 2:
        a, b = a[..., None], b[..., None]
    ok = np.abs(a - b) <= rel * np.abs(b) + abs_
    return float(np.mean(np.all(ok, axis=-1)))


def rel_mean_error(a, b) -> float:
    """|mean(a) - mean(b)| / max(|mean(b)|, 1e-12), over every pixel and channel."""
    ma, mb = float(np.mean(a)), float(np.mean(b))
    return abs(ma - mb) / max(abs(mb), 1e-12)
