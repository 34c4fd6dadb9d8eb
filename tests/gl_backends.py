"""The headless backends the representative GL tests run on, each test once per backend.

`@on_both_backends` parametrizes a test's `gl_ctx` (the session context of conftest.py)
over EGL and OSMesa. Which tests carry it (a subset, to keep the suite quick): every
stage's GL-vs-oracle test once (prepass G-buffer and ids, path tracer radiance, compose,
temporal and spatial RNLM, SSAO, SSDO, the SVGF chain) and the closed-form physics
(furnaces, Lambert plane under a sky, energy never gained, reproducible seeds). The rest of
the suite runs on the default backend (MGL_GI_BACKEND, else auto: EGL, then OSMesa);
`MGL_GI_BACKEND=osmesa pytest` runs all of it on OSMesa.
"""
from __future__ import annotations

import pytest

BACKENDS = ("egl", "osmesa")

on_both_backends = pytest.mark.parametrize("gl_ctx", BACKENDS, indirect=True)
