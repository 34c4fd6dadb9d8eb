"""The viewer's keys: one table, from which the key handler and the help text are both made.

A `Binding` names glfw keys (`glfw.KEY_<name>`), the Viewer method a press calls and its
arguments (others with Shift held, where they differ). The keys that pick a view are the
views' own (views.py); the movement keys are held, not pressed (`MOVE_KEYS`, polled every
frame by Viewer._move_camera).
"""
from __future__ import annotations

from dataclasses import dataclass

from .views import VIEWS


@dataclass(frozen=True)
class Binding:
    keys: tuple[str, ...]            # glfw key names without the KEY_ prefix
    label: str                       # how the help names the keys
    action: str                      # the Viewer method a press calls
    help: str
    args: tuple = ()
    shift_args: tuple | None = None  # with Shift held, if they differ


BINDINGS = (
    Binding(("TAB",), "Tab", "cycle_view", "next buffer (Shift+Tab: previous)", (1,), (-1,)),
    Binding(("N",), "N", "next_denoiser", "next denoiser"),
    Binding(("RIGHT_BRACKET",), "]", "step_bounces", "bounces + 1", (1,)),
    Binding(("LEFT_BRACKET",), "[", "step_bounces", "bounces - 1", (-1,)),
    Binding(("EQUAL", "KP_ADD"), "=", "scale_spp", "samples per pixel x2", (2.0,)),
    Binding(("MINUS", "KP_SUBTRACT"), "-", "scale_spp", "samples per pixel / 2", (0.5,)),
    Binding(("PERIOD",), ".", "step_exposure", "exposure + half a stop", (0.5,)),
    Binding(("COMMA",), ",", "step_exposure", "exposure - half a stop", (-0.5,)),
    Binding(("P", "F12"), "P or F12", "save_screenshot", "screenshot (PNG of the view + EXR of the beauty and "
            "its buffers)"),
    Binding(("C",), "C", "save_camera_key", "save the camera as [[camera.keys]]"),
    Binding(("R",), "R", "reset_camera", "back to the scene's camera"),
    Binding(("H",), "H", "print_help", "this help"),
    Binding(("ESCAPE",), "Esc", "quit", "quit"),
)

# Held keys: glfw key name -> (forward, right, up) of the fly camera's motion.
MOVE_KEYS = {"W": (1, 0, 0), "S": (-1, 0, 0), "D": (0, 1, 0), "A": (0, -1, 0), "E": (0, 0, 1), "Q": (0, 0, -1)}
FAST_KEYS = ("LEFT_SHIFT", "RIGHT_SHIFT")     # held: 4x faster
FAST = 4.0


def key_table(glfw) -> dict[int, Binding]:
    """glfw key code -> its Binding."""
    table = {}
    for b in BINDINGS:
        for k in b.keys:
            table[getattr(glfw, f"KEY_{k}")] = b
    return table


def help_text() -> str:
    """The keys, as `H` prints them and `mgl-gi view --help` ends with."""
    import textwrap
    views = ", ".join(f"{v.key} {v.name}" for v in VIEWS)
    lines = ["mgl-gi view keys",
             "  W A S D        move forward / left / back / right    Q E   down / up    Shift: 4x faster",
             "  mouse drag     look around (left button)             scroll: movement speed"]
    lines += textwrap.wrap(f"show {views} (buffers this pipeline lacks are skipped)", 96,
                           initial_indent="  views          ", subsequent_indent=" " * 17)
    lines += [f"  {b.label:<14} {b.help}" for b in BINDINGS]
    return "\n".join(lines)
