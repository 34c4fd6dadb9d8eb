"""Packaging that tells the truth: one version, the declared licence shipped, type information,
the OpenEXR minimum that has OpenEXR.File, and the scene format documented in the repository."""
from __future__ import annotations

import importlib.metadata
import re
from pathlib import Path

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib  # type: ignore[no-redef]

import mgl_gi
from mgl_gi.scene import load

ROOT = Path(__file__).resolve().parent.parent
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())


def test_one_source_for_the_version():
    """pyproject reads the version from mgl_gi/_version.py; the installed metadata and
    mgl_gi.__version__ agree; no other module writes a version string."""
    project = PYPROJECT["project"]
    assert "version" not in project and "version" in project["dynamic"]
    assert PYPROJECT["tool"]["setuptools"]["dynamic"]["version"] == {"attr": "mgl_gi._version.__version__"}
    assert importlib.metadata.version("mgl_gi") == mgl_gi.__version__
    for py in (ROOT / "mgl_gi").rglob("*.py"):
        if py.name != "_version.py":
            assert not re.search(r"__version__\s*=", py.read_text()), py


def test_license_matches_the_declared_one():
    assert PYPROJECT["project"]["license"] == {"text": "MIT"}
    text = (ROOT / "LICENSE").read_text()
    assert text.startswith("MIT License") and "WITHOUT WARRANTY OF ANY KIND" in text
    assert PYPROJECT["tool"]["setuptools"]["license-files"] == ["LICENSE"]


def test_py_typed_is_shipped():
    assert (ROOT / "mgl_gi" / "py.typed").is_file()
    assert "py.typed" in PYPROJECT["tool"]["setuptools"]["package-data"]["mgl_gi"]


def test_blue_noise_masks_are_shipped():
    """The path tracer's default sampler reads mgl_gi/data/blue_noise_64.npy: it is package data."""
    from mgl_gi.blue_noise import MASK_FILE
    assert MASK_FILE.is_file() and MASK_FILE.parent == ROOT / "mgl_gi" / "data"
    assert "data/*.npy" in PYPROJECT["tool"]["setuptools"]["package-data"]["mgl_gi"]


def test_openexr_minimum_has_file():
    """The declared minimum is 3.3: tools/check_openexr_versions.py found 3.2.12 without
    OpenEXR.File and 3.3.0 writing and reading mgl_gi's EXR files."""
    import OpenEXR
    assert "openexr>=3.3" in [d.split("#")[0].strip() for d in PYPROJECT["project"]["dependencies"]]
    assert hasattr(OpenEXR, "File")


def test_scene_format_is_documented_in_the_repository():
    """docs/scene-format.md exists, the README links it, and it names every table, shape,
    light kind and material key the loader accepts (so a new key cannot go undocumented)."""
    doc = (ROOT / "docs" / "scene-format.md").read_text()
    assert "docs/scene-format.md" in (ROOT / "README.md").read_text()
    for word in ("[render]", "[camera]", "[[camera.keys]]", "[environment]", "[options]", "[materials.",
                 "[[objects]]", "[[lights]]", "glossy_threshold", "velocity", "scene_from_dict"):
        assert word in doc, word
    for shape in load._SHAPES:
        assert f"| `{shape}` |" in doc, shape
    for kind in load._LIGHTS:
        assert f"| `{kind}` |" in doc, kind
    for key in ("albedo", "roughness", "metallic", "specular", "emission", "rotate_y", "translate", "iterations"):
        assert key in doc, key
