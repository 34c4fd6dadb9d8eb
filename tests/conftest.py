"""Shared fixtures: one headless GL context for the whole session (llvmpipe in CI), and every
Pipeline (so every Renderer) a test makes released when the test ends, passed or failed.

Scenes the tests build are in tests/scenes.py."""
from __future__ import annotations

import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
SCENES = ROOT / "scenes"


def missing(reason: str):
    """What a test needs is not on this machine (a GL backend, a tool, a [test] dependency): a
    skip that says why, and in CI (CI=true: .ci/run installs the tools and the [test] extras, so
    nothing may be missing there) a failure, so that no skip hides a feature CI could run."""
    if os.environ.get("CI"):
        pytest.fail(f"{reason} (CI=true: .ci/run and the [test] extras provide it)")
    pytest.skip(reason)


def needs(available: bool, reason: str):
    """A marker for tests that need something optional: skipped with `reason` where it is not
    available, except in CI, where the tests run (and fail: `missing`'s rule, as a marker)."""
    return pytest.mark.skipif(not available and not os.environ.get("CI"), reason=reason)


def require(module: str, reason: str):
    """`module` imported, or `missing(reason)`."""
    import importlib
    try:
        return importlib.import_module(module)
    except ImportError as e:
        missing(f"{reason}: {e}")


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
        missing(f"no OpenGL 4.3 context{f' from {backend}' if backend else ''} on this machine: {e}")
    yield ctx
    release_context(ctx)


@pytest.fixture
def scenes_dir() -> Path:
    return SCENES


@pytest.fixture(autouse=True)
def release_pipelines(monkeypatch):
    """Releases, after each test, the pipelines it made and did not release itself: a test that
    fails half-way leaks no textures or buffers into the next ones on the shared context."""
    from mgl_gi.pipeline import Pipeline
    made, released = [], set()
    create, release = Pipeline.__post_init__, Pipeline.release

    def tracked_create(self):
        create(self)
        made.append(self)

    def tracked_release(self, *a, **kw):
        released.add(id(self))
        return release(self, *a, **kw)

    monkeypatch.setattr(Pipeline, "__post_init__", tracked_create)
    monkeypatch.setattr(Pipeline, "release", tracked_release)
    yield made
    for p in made:
        if id(p) not in released:
            release(p)
