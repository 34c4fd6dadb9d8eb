"""Shared fixtures: one headless GL context for the whole session (llvmpipe in CI)."""
from __future__ import annotations

import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
SCENES = ROOT / "scenes"


@pytest.fixture(scope="session")
def gl_ctx(request):
    """A standalone OpenGL 4.3+ context. In CI (CI=true) a missing context is a failure, not a skip.

    Its backend is the default one (MGL_GI_BACKEND, else auto) unless the test is
    parametrized over backends (gl_backends.on_both_backends: request.param names one).
    """
    from mgl_gi.gl.context import create_context, release_context
    from mgl_gi.errors import GLContextError
    backend = getattr(request, "param", None)
    try:
        ctx = create_context(backend=backend)
    except GLContextError as e:
        if os.environ.get("CI"):
            raise
        pytest.skip(f"no OpenGL 4.3 context{f' from {backend}' if backend else ''} on this machine: {e}")
    yield ctx
    release_context(ctx)


@pytest.fixture
def scenes_dir() -> Path:
    return SCENES
