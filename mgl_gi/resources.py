"""Where the GLSL sources and built-in scenes are, installed or in a checkout."""
from __future__ import annotations

from pathlib import Path

_PACKAGE = Path(__file__).resolve().parent


def _data_dir(name: str) -> Path:
    installed = _PACKAGE / "_data" / name      # a wheel (setup.py copies it there)
    if installed.is_dir():
        return installed
    checkout = _PACKAGE.parent / name          # an editable install or a checkout
    if checkout.is_dir():
        return checkout
    raise FileNotFoundError(f"mgl_gi: cannot find the '{name}' folder (looked in {installed} and {checkout})")


def glsl_dir() -> Path:
    """The folder holding the stage shaders and lib/."""
    return _data_dir("glsl")


def scenes_dir() -> Path:
    """The folder holding the built-in scene files."""
    return _data_dir("scenes")


def builtin_scene(name: str) -> Path:
    """Path of a built-in scene by stem, e.g. 'paper_room'."""
    return scenes_dir() / f"{name}.toml"
