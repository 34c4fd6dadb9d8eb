"""Intel Open Image Denoise on each frame's `radiance`, with albedo and normal guides: the
offline-quality peer in the benchmarks (`denoise="oidn"`).

A CPU step between the path trace and compose, not a GLSL stage: it reads the buffers
back, runs OIDN's "RT" filter (hdr, the noisy albedo and normal as guides, as the path
tracer gives them: cleanAux off) on the CPU, and writes the denoised estimate back into
`radiance`, which compose shows as it is (no remodulation). It has no NumPy oracle: OIDN
is the reference here; tests/test_oidn.py checks that it runs, stays finite and lowers the
error. `pyoidn` is an optional dependency (pip install pyoidn).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import MglGiError
from ..graph import Reflection
from .base import FrameContext, RenderPass
from .params import PassParams, one_of, param

QUALITIES = ("high", "balanced", "fast")


def load_oidn():
    """pyoidn's `denoise` function, or MglGiError (one line) saying how to install it."""
    try:
        from pyoidn.denoise import denoise
    except Exception as e:  # ImportError, or its shared libraries failing to load (OSError)
        raise MglGiError(f"denoise='oidn' needs the optional package pyoidn, which cannot be imported "
                         f"({type(e).__name__}: {e}); pip install pyoidn") from None
    return denoise


def oidn_available() -> tuple[bool, str]:
    """(True, "") when OIDN can run here, else (False, the reason)."""
    try:
        load_oidn()
    except MglGiError as e:
        return False, str(e)
    return True, ""


def guides(radiance: np.ndarray, albedo: np.ndarray, normal: np.ndarray):
    """The three H x W x 3 float32 images OIDN takes: radiance finite and >= 0 (HDR input must
    be non-negative), albedo in [0, 1], normal in [-1, 1]."""
    rad = np.nan_to_num(radiance[..., :3], nan=0.0, posinf=0.0, neginf=0.0)
    rad = np.clip(rad, 0.0, np.finfo(np.float32).max).astype(np.float32)
    alb = np.clip(np.nan_to_num(albedo[..., :3]), 0.0, 1.0).astype(np.float32)
    nrm = np.clip(np.nan_to_num(normal[..., :3]), -1.0, 1.0).astype(np.float32)
    return np.ascontiguousarray(rad), np.ascontiguousarray(alb), np.ascontiguousarray(nrm)


class Oidn(RenderPass):
    name = "oidn"
    cpu = True                         # timed on the CPU: GL timer queries cannot see it

    @dataclass(frozen=True)
    class Params(PassParams):
        quality: str = param("high", one_of(*QUALITIES))    # OIDN's quality preset

    def __init__(self, params: "Oidn.Params | None" = None):
        super().__init__(params)
        self._denoise = load_oidn()    # fail at construction, before any frame is rendered

    def reflect(self, features, settings) -> Reflection:
        return Reflection(self.name).read("radiance", "albedo", "normal").write("radiance")

    def run(self, fc: FrameContext) -> None:
        b = self.host_buffers(fc)
        rad, alb, nrm = guides(b.read("radiance"), b.read("albedo"), b.read("normal"))
        try:
            out = self._denoise(rad, albedo=alb, normal=nrm, hdr=True, quality=self.params.quality)
        except Exception as e:
            raise MglGiError(f"oidn: Open Image Denoise failed ({type(e).__name__}: {e})") from None
        out = np.nan_to_num(out, nan=0.0, posinf=0.0, neginf=0.0)
        b.write("radiance", np.clip(out, 0.0, None))
