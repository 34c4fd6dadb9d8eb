"""Every malformed scene gets one clear line (file, key, expected, found), exit code 2,
no traceback, and no output file left behind."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from mgl_gi import load_scene
from mgl_gi.errors import SceneError

BROKEN = Path(__file__).parent / "broken_scenes"

# file -> the key the message must name
CASES = {
    "unknown_key.toml": "camera.positon",
    "wrong_type.toml": "render.width",
    "missing_material.toml": "objects[0].material",
    "negative_radius.toml": "objects[0].radius",
    "bad_toml.toml": "<toml>",
    "vec_length.toml": "camera.position",
    "unknown_shape.toml": "objects[0].shape",
    "albedo_over_one.toml": "materials.hot.albedo",
    "zero_area_light.toml": "lights[0].edge2",
    "roughness_range.toml": "materials.m.roughness",
    "fov_range.toml": "camera.fov_y",
    "missing_required.toml": "objects[0].center",
    "missing_mesh_file.toml": "objects[0].file",
    "nan_value.toml": "environment.radiance",
    "objects_not_array.toml": "objects",
    "camera_degenerate.toml": "camera.look_at",
}


def test_every_broken_scene_has_a_case():
    assert sorted(p.name for p in BROKEN.glob("*.toml")) == sorted(CASES)


@pytest.mark.parametrize("name", sorted(CASES))
def test_loader_message_names_file_and_key(name):
    with pytest.raises(SceneError) as info:
        load_scene(BROKEN / name)
    msg = str(info.value)
    assert "\n" not in msg
    assert msg.startswith(str(BROKEN / name) + ": ")
    assert f": {CASES[name]}: expected " in msg
    assert ", found " in msg


@pytest.mark.parametrize("name", ["unknown_key.toml", "negative_radius.toml", "bad_toml.toml", "missing_material.toml"])
def test_cli_exit_code_2_one_line_no_output(name, tmp_path):
    out = tmp_path / "out.png"
    proc = subprocess.run([sys.executable, "-m", "mgl_gi", "render", str(BROKEN / name), "--out", str(out)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith("mgl-gi: error: ") and CASES[name] in lines[0]
    assert "Traceback" not in proc.stderr
    assert list(tmp_path.iterdir()) == []


def test_missing_scene_file(tmp_path):
    with pytest.raises(SceneError, match="no such file"):
        load_scene(tmp_path / "nope.toml")
