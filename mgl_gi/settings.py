"""The render settings' limits, defaults and rules: one definition for the CLI, the scene file and the API.

Every numeric setting a user can give (a `[render]` key, a command-line option, a
`Renderer` argument) is checked against its `Limit` here, so the three say the same
thing in the same words ("expected an integer <= 16384, found 16385"). The rules
that fill in what was left out are written once, in `default_jitter`, `default_frame_jitter`
and `default_denoiser`, and `frame_settings` applies them; `Renderer`, `Pipeline` and the
viewer all get their `FrameSettings` through it or check them with `check_frame_settings`.

This module imports nothing heavy (the scene loader uses it).
"""
from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

from .errors import MglGiError

DENOISERS = ("rnlm", "none", "svgf", "oidn")
DEFAULT_DENOISER = "rnlm"


@dataclass(frozen=True)
class Limit:
    """The range of one numeric setting, and why it is that range."""
    name: str
    kind: type              # int or float
    minimum: float
    maximum: float
    why: str = ""           # shown in --help

    def range_text(self) -> str:
        """'1..16384' for integers, '-32 to 32' for numbers."""
        lo, hi = _num(self.minimum), _num(self.maximum)
        return f"{lo}..{hi}" if self.kind is int else f"{lo} to {hi}"

    def problem(self, value) -> str | None:
        """What was expected, if `value` is not a valid value of this setting; None if it is."""
        if self.kind is int:
            if isinstance(value, bool) or not isinstance(value, numbers.Integral):
                return "an integer"
            if value < self.minimum:
                return f"an integer >= {_num(self.minimum)}"
            if value > self.maximum:
                return f"an integer <= {_num(self.maximum)}"
            return None
        if isinstance(value, bool) or not isinstance(value, numbers.Real):
            return "a number"
        if not math.isfinite(value):
            return f"a finite number ({self.range_text()})"
        if value < self.minimum:
            return f"a number >= {_num(self.minimum)}"
        if value > self.maximum:
            return f"a number <= {_num(self.maximum)}"
        return None

    def check(self, value, where: str | None = None):
        """`value` as int or float; MglGiError "<where>: expected ..., found ..." when out of range."""
        expected = self.problem(value)
        if expected is not None:
            raise MglGiError(f"{where or self.name}: expected {expected}, found {value!r}")
        return int(value) if self.kind is int else float(value)


def _num(x) -> str:
    return str(int(x)) if float(x).is_integer() else repr(float(x))


# The same numbers the scene format documents (DESIGN.md): the CLI and the API take no more.
LIMITS: dict[str, Limit] = {lim.name: lim for lim in (
    Limit("width", int, 1, 16384, "the scene format's limit; a GL driver's may be lower"),
    Limit("height", int, 1, 16384, "the scene format's limit; a GL driver's may be lower"),
    # the RNG gives each sample 64 streams in a 32-bit counter (glsl/lib/rng.glsl): 2^26 samples
    Limit("spp", int, 1, 2 ** 26, "the RNG's sample counter"),
    Limit("bounces", int, 0, 16, "the path tracer's loop bound"),
    Limit("seed", int, 0, 2 ** 32 - 1, "a 32-bit unsigned integer in the shaders"),
    Limit("frame", int, 0, 2 ** 32 - 1, "a 32-bit unsigned integer in the shaders"),
    Limit("frames", int, 1, 1_000_000, "one sequence"),
    Limit("exposure", float, -32.0, 32.0, "stops; 2^32 is far past any display"),
    Limit("scale", float, 0.125, 8.0, "the viewer's window size / render size"),
)}


def check(name: str, value, where: str | None = None):
    """Checks one setting against its limit (see LIMITS); returns it as int or float."""
    return LIMITS[name].check(value, where)


# ----------------------------------------------------------------------------------------------
# The rules for what was left out (written here and nowhere else)
# ----------------------------------------------------------------------------------------------

def default_jitter(spp: int) -> bool:
    """Jitter (a random point in the pixel per sample, a box filter) when spp > 1: many samples
    per pixel are antialiased; one sample stays at the pixel centre, like the G-buffer."""
    return spp > 1


# The denoisers whose default is the frame jitter. None: measured against box-filtered references (tools/sweep.py, 160x90, 16 frames),
# rnlm with the frame jitter is worse along a moving camera than without it, whose geometric
# antialiasing (the resolve pass) wins (paper_room relMSE 0.0162 against 0.0068, moving_object
# 0.0140 against 0.0081); on a still view it catches up after ~64 frames and converges further
# (static paper_room, 256 frames: 0.0012 against 0.0017; at 16 frames 0.0038 against 0.0031).
FRAME_JITTER_DENOISERS: tuple[str, ...] = ()


def default_frame_jitter(spp: int, denoise: str) -> bool:
    """The frame's subpixel jitter (Halton(2, 3), mgl_gi/jitter.py) for the denoisers of
    FRAME_JITTER_DENOISERS at 1 spp. Off otherwise: without a history each frame would show
    one random point of its pixels, and with spp > 1 `jitter` already spreads the samples."""
    return spp == 1 and denoise in FRAME_JITTER_DENOISERS


def default_denoiser(spp: int) -> str:
    """The paper's reconstruction (rnlm) at 1 spp; 'none' for more (a reference is not filtered)."""
    return DEFAULT_DENOISER if spp == 1 else "none"


def frame_settings(render, *, denoise: str | None = None, jitter: bool | None = None, exposure: float = 0.0,
                   tonemap: str = "clamp", precision: str = "full", frame_jitter: bool | None = None):
    """The FrameSettings for a scene's `RenderSettings` (after overrides): the rules fill in
    `denoise`, `jitter` and `frame_jitter` left as None, and every value is checked (MglGiError,
    one line)."""
    from .passes.base import FrameSettings
    check_render_settings(render)
    if jitter is None:
        jitter = default_jitter(render.spp)
    if denoise is None:
        denoise = default_denoiser(render.spp)
    if frame_jitter is None:
        frame_jitter = default_frame_jitter(render.spp, denoise)
    fs = FrameSettings(render.width, render.height, render.spp, render.bounces, render.seed, jitter, denoise,
                       exposure, tonemap, precision, frame_jitter)
    check_frame_settings(fs)
    return fs


def check_render_settings(render) -> None:
    """Checks width, height, spp, bounces and seed (a RenderSettings or FrameSettings)."""
    for name in ("width", "height", "spp", "bounces", "seed"):
        check(name, getattr(render, name))


def check_frame_settings(fs) -> None:
    """Checks every field of a FrameSettings (made by `frame_settings` or by hand)."""
    from .buffers import PRECISIONS
    from .tonemap import TONEMAP_NAMES
    check_render_settings(fs)
    check("exposure", fs.exposure)
    if not (isinstance(fs.jitter, bool) or type(fs.jitter).__name__ == "bool_"):
        raise MglGiError(f"jitter: expected True, False or None (the rule: on when spp > 1), found {fs.jitter!r}")
    if not (isinstance(fs.frame_jitter, bool) or type(fs.frame_jitter).__name__ == "bool_"):
        raise MglGiError(f"frame_jitter: expected True, False or None (the rule: settings.default_frame_jitter), "
                         f"found {fs.frame_jitter!r}")
    _choice("denoiser", fs.denoise, DENOISERS)
    _choice("tone map", fs.tonemap, TONEMAP_NAMES)
    _choice("precision", fs.precision, PRECISIONS)


def _choice(what: str, value, choices: tuple) -> None:
    if value not in choices:
        shown = f"'{value}'" if isinstance(value, str) else repr(value)
        raise MglGiError(f"unknown {what} {shown} (choose from {', '.join(choices)})")
