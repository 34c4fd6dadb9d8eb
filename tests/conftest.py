"""Shared fixtures: one headless GL context for the whole session (llvmpipe in CI)."""
from __future__ import annotations

import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
SCENES = ROOT / "scenes"


@pytest.fixture(scope="session")
def gl_ctx():
    """A standalone OpenGL 4.3+ context. In CI (CI=true) a missing context is a failure, not a skip."""
    from mgl_gi.gl.context import create_context
    from mgl_gi.errors import GLContextError
    try:
        ctx = create_context()
    except GLContextError as e:
        if os.environ.get("CI"):
            raise
        pytest.skip(f"no OpenGL 4.3 context on this machine: {e}")
    yield ctx
    ctx.release()


@pytest.fixture
def scenes_dir() -> Path:
    return SCENES
