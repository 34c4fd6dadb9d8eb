"""The tone maps: one table that every part of mgl_gi takes its list from.

Each entry has a name (the CLI's `--tonemap` choices, `FrameSettings.tonemap`), the number
the shaders know it by (`TONEMAP_<NAME>` in glsl/lib/tonemap.glsl, the one GLSL definition
of the curves, included by compose.glsl and the viewer's blit.glsl) and its curve in NumPy
for the CPU path of PNG output (`mgl_gi.io.apply_tonemap`). The oracle
(mgl_gi/oracle/compose.py) writes the curves again on its own, as an oracle must, but takes
the names from here; tests/test_compose.py holds the GLSL, this table and the oracle to the
same values.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from .errors import MglGiError


@dataclass(frozen=True)
class ToneMap:
    name: str
    id: int                                       # TONEMAP_<NAME> in glsl/lib/tonemap.glsl
    curve: Callable[[np.ndarray], np.ndarray]     # x >= 0 -> display value, clipped to [0, 1] after
    doc: str


def _aces(x):
    return (x * (2.51 * x + 0.03)) / (x * (2.43 * x + 0.59) + 0.14)


TONEMAPS: dict[str, ToneMap] = {t.name: t for t in (
    ToneMap("clamp", 0, lambda x: x, "clip to [0, 1]"),
    ToneMap("reinhard", 1, lambda x: x / (1.0 + x), "x / (1 + x)"),
    ToneMap("aces", 2, _aces, "Narkowicz's fit of the ACES filmic curve, (x (2.51 x + 0.03)) / "
                              "(x (2.43 x + 0.59) + 0.14), on x as given (no 0.6 pre-exposure), clipped"),
)}
TONEMAP_NAMES: tuple[str, ...] = tuple(TONEMAPS)
DEFAULT_TONEMAP = "clamp"


def tonemap(name: str) -> ToneMap:
    """The table's entry, or MglGiError naming the choices."""
    try:
        return TONEMAPS[name]
    except (KeyError, TypeError):
        raise MglGiError(f"unknown tone map '{name}' (choose from {', '.join(TONEMAP_NAMES)})") from None
