"""The first vertex's delta-light visibility codes (glsl/lib/shadow.glsl): the oracle's twin.

The path tracer leaves, per pixel, the code of its first sample's NEE at the primary hit
(oracle/pathtrace.py `shadow_codes`, the GL side's diffuse.w): i + 1 where it sampled delta
light i < MAX_SHADOW_CODE (a point light, a sun of angle 0) and that light lights the point,
-(i + 1) where it does not, 0 for any other sample. Two codes of the same light with opposite
signs lie on the two sides of its shadow edge; the filters (SHADOW_STOP) give such a neighbour
weight 0.
"""
from __future__ import annotations

import numpy as np

# Codes go to the first 7 lights of the light table (the GL side carries an index + 1 of 3 bits
# with the guide); a later delta light's sample gets 0, as an area light's.
MAX_SHADOW_CODE = 7


def across_shadow_edge(code_a: np.ndarray, code_b: np.ndarray) -> np.ndarray:
    """Whether two codes are the same delta light, lit on one side and not on the other."""
    code_a, code_b = np.asarray(code_a), np.asarray(code_b)
    return (code_a == -code_b) & (code_a != 0.0)


def codes_of(inp: dict) -> np.ndarray:
    """The codes as the filters read them: the diffuse input's .w (H x W, float64)."""
    return np.asarray(inp["diffuse"], np.float64)[..., 3]


def stops(length: np.ndarray, shadow_frames: float, frame_jitter: bool) -> np.ndarray:
    """Where the filters stop at shadow edges: histories shorter than `shadow_frames` on pixel
    centres, every one with the frame jitter (the passes' u_shadow_frames)."""
    return np.asarray(length) < (np.inf if frame_jitter else shadow_frames)
