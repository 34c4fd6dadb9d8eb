"""Scene files: the built-in scenes load, features are detected, camera keys interpolate."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mgl_gi import load_scene, scene_features
from mgl_gi.scene import model as m
from mgl_gi.scene.load import parse_scene, scene_warnings


@pytest.mark.parametrize("name", ["cornell", "paper_room", "mandelbulb", "glossy", "cornell_sphere_light",
                                  "corridor_lamps"])
def test_builtin_scenes_load(scenes_dir, name):
    scene = load_scene(scenes_dir / f"{name}.toml")
    assert scene.objects and scene.render.width > 0


@pytest.mark.parametrize("name, expected", [
    ("cornell", dict(has_glossy=False, has_matte=True, has_specular=False, has_sdf=False, has_quad_light=True,
                     has_motion=False, has_emissive=True)),
    ("glossy", dict(has_glossy=True, has_matte=True, has_specular=True, has_torus=True, has_sdf=True,
                    has_point_light=True, has_delta_light=True)),
    ("mandelbulb", dict(has_mandelbulb=True, has_sdf=True, has_sun=True, has_motion=True, has_environment=True,
                        has_delta_light=False)),
    ("paper_room", dict(has_glossy=True, has_matte=True, has_emissive=True, has_motion=True, has_sun=True,
                        has_box_light=True, has_sphere_light=False, num_lights=2, has_delta_light=True)),
    ("cornell_sphere_light", dict(has_quad_light=False, has_sphere_light=True, has_emissive=True, num_lights=1,
                                  has_delta_light=False)),
    ("corridor_lamps", dict(has_sphere_light=True, has_environment=False, num_lights=8)),
])
def test_features(scenes_dir, name, expected):
    f = scene_features(load_scene(scenes_dir / f"{name}.toml"))
    for key, value in expected.items():
        assert getattr(f, key) == value, key


def test_defines_follow_features(scenes_dir):
    d = scene_features(load_scene(scenes_dir / "cornell.toml")).defines()
    assert d == {"HAS_QUAD_LIGHT": 1}          # no SDF, no specular lobe, no mesh code compiled in


def test_camera_keys_interpolate_and_hold():
    cam = m.Camera(keys=(m.CameraKey(0, (0.0, 0.0, 0.0), (0.0, 0.0, -1.0)),
                         m.CameraKey(10, (10.0, 0.0, 0.0), (10.0, 0.0, -1.0))))
    assert cam.at(5).position == (5.0, 0.0, 0.0)
    assert cam.at(-3).position == (0.0, 0.0, 0.0)      # held before the first key
    assert cam.at(42).position == (10.0, 0.0, 0.0)     # held after the last
    assert cam.animated


def test_defaults_and_overrides():
    scene = parse_scene({}, Path("empty.toml"))
    assert scene.render == m.RenderSettings() and scene.objects == ()
    assert scene.with_render(width=8, spp=None).render.width == 8
    assert scene.with_render(width=8, spp=None).render.spp == 1


def test_glossy_threshold_option():
    data = {"materials": {"a": {"roughness": 0.3, "specular": 0.04}},
            "objects": [{"shape": "sphere", "center": [0, 0, 0], "radius": 1.0, "material": "a"}]}
    assert scene_features(parse_scene(data, Path("s.toml"))).has_glossy
    data["options"] = {"glossy_threshold": 0.2}
    assert not scene_features(parse_scene(data, Path("s.toml"))).has_glossy


@pytest.mark.parametrize("spheres, quad_lights, warned", [(2049, 0, False), (2050, 0, True), (2048, 2, True)],
                         ids=["2049_objects", "2050_objects", "2048_objects_and_2_quad_lights"])
def test_a_scene_past_the_exact_half_object_index_is_warned_about(spheres, quad_lights, warned):
    """rnlm's history keeps object indices as half floats, exact up to index 2048 (2049 objects; a
    quad light is an object of its own on the GPU): one scene warning past that, naming the count
    and the file."""
    data = {"materials": {"white": {"albedo": [0.7, 0.7, 0.7]}},
            "objects": [{"shape": "sphere", "center": [float(i), 0.0, 0.0], "radius": 0.4, "material": "white"}
                        for i in range(spheres)],
            "lights": [{"kind": "quad", "corner": [0.0, 3.0, float(k)], "edge1": [1.0, 0.0, 0.0],
                        "edge2": [0.0, 0.0, 0.5], "radiance": [1.0, 1.0, 1.0]} for k in range(quad_lights)]}
    # the limit is the half float's: every index up to 2048 exact, 2049 not (indices are 0-based:
    # 2049 objects use 0..2048; the sky's -1 is exact too)
    assert float(np.float16(2048.0)) == 2048.0 and float(np.float16(2049.0)) != 2049.0
    said = [w for w in scene_warnings(parse_scene(data, Path("many.toml"))) if "half floats" in w]
    assert len(said) == int(warned)
    if warned:
        assert said[0].startswith("many.toml: ") and f"{spheres + quad_lights} objects" in said[0]
