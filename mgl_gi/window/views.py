"""What the viewer can show: a view is a buffer of the pool and how to map it to the screen."""
from __future__ import annotations

from dataclasses import dataclass

from ..errors import MglGiError

MODE_SRGB8, MODE_LINEAR, MODE_NORMAL, MODE_DEPTH, MODE_SCALAR, MODE_SIGNED = range(6)


@dataclass(frozen=True)
class View:
    name: str                    # what the title and the messages call it
    buffers: tuple[str, ...]     # BufferPool names, first present wins (names other passes may use)
    mode: int                    # how the blit maps the texels to colours
    key: str                     # the key that shows it
    exposed: bool = False        # multiplied by the exposure and tone mapped like the beauty
    scale: float = 1.0           # MODE_SCALAR / MODE_SIGNED: value that maps to white


# Buffers the reconstruction adds (ao, do, confidence, history length) exist only when its
# passes ran; a view whose buffers are all missing is skipped, not an error.
VIEWS = (
    View("beauty", ("display",), MODE_SRGB8, "1"),
    View("raw", ("radiance",), MODE_LINEAR, "2", exposed=True),
    View("albedo", ("albedo",), MODE_LINEAR, "3"),
    View("normal", ("normal",), MODE_NORMAL, "4"),
    View("depth", ("depth",), MODE_DEPTH, "5"),
    View("diffuse", ("diffuse",), MODE_LINEAR, "6", exposed=True),
    View("specular", ("specular",), MODE_LINEAR, "7", exposed=True),
    View("ao", ("ao",), MODE_SCALAR, "8"),
    View("do", ("do",), MODE_LINEAR, "9"),
    View("confidence", ("confidence",), MODE_SCALAR, "0"),
    View("history length", ("history_length", "history_len", "history_count", "history_frames"),
         MODE_SCALAR, "L", scale=32.0),
    View("motion", ("motion",), MODE_SIGNED, "M", scale=8.0),
    View("emission", ("emission",), MODE_LINEAR, "I", exposed=True),
)
VIEW_NAMES = tuple(v.name for v in VIEWS)


def view_by_name(name: str) -> View:
    for v in VIEWS:
        if v.name == name or v.name.replace(" ", "_") == name:
            return v
    raise MglGiError(f"unknown view '{name}' (choose from {', '.join(n.replace(' ', '_') for n in VIEW_NAMES)})")


def view_buffer(view: View, pool) -> str | None:
    """The pool buffer that holds `view`, or None when this pipeline has none of its buffers."""
    return next((b for b in view.buffers if b in pool), None)

