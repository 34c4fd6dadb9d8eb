"""Scenes built in code: scene_from_dict (the file's schema and messages), mesh_from_arrays and
scene_from_trimesh (node transforms, colours, a framing camera and a sky by default), each
against the equivalent scene file."""
from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import trimesh

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib  # type: ignore[no-redef]

import mgl_gi
import mgl_gi.io
from mgl_gi.errors import MglGiError, SceneError
from mgl_gi.resources import scenes_dir
from mgl_gi.scene.gpu import camera_basis

BROKEN = Path(__file__).parent / "broken_scenes"

# A directly lit scene without noise: a delta sun, one bounce, no specular lobe, no filter.
BASE = """
[render]
width = 64
height = 48
bounces = 1
[camera]
position = [0.9, 0.9, 2.2]
look_at = [0.0, 0.25, 0.0]
fov_y = 40.0
[environment]
radiance = [0.0, 0.0, 0.0]
[materials.floor]
albedo = [0.7, 0.7, 0.7]
specular = 0.0
[materials.part]
albedo = [{r}, {g}, {b}]
specular = 0.0
[[lights]]
kind = "sun"
direction = [0.4, 1.0, 0.6]
irradiance = [3.0, 3.0, 3.0]
"""
FLOOR_QUAD = """
[[objects]]
shape = "quad"
corner = [-1.0, 0.0, 1.0]
edge1 = [2.0, 0.0, 0.0]
edge2 = [0.0, 0.0, -2.0]
material = "floor"
"""
BOX = """
[[objects]]
shape = "box"
center = [0.1, 0.2, -0.1]
size = [0.6, 0.4, 0.5]
rotate_y = 30.0
material = "part"
"""
COLOR8 = (204, 76, 51)           # the part's colour as trimesh stores it (8 bits)


def _render(scene, ctx):
    r = mgl_gi.Renderer(scene, ctx=ctx, denoise="none")
    out = r.render(0, aovs=("object_id", "albedo"))
    r.release()
    return out


def _close_where_covered(a, b, rel, max_edge_fraction):
    """Pixels covered (something hit) in both, and the fraction of pixels whose coverage differs."""
    cov_a, cov_b = a["object_id"] >= 0, b["object_id"] >= 0
    differ = np.count_nonzero(cov_a != cov_b) / cov_a.size
    assert differ <= max_edge_fraction, differ
    both = cov_a & cov_b
    ok = np.all(np.abs(a["color"] - b["color"]) <= rel * np.abs(b["color"]) + 1e-6, axis=-1)
    return both, ok


@pytest.mark.parametrize("name", sorted(p.stem for p in scenes_dir().glob("*.toml")))
def test_dict_gives_the_scene_the_file_gives(name):
    """Every shipped scene: its TOML parsed by tomllib and handed to scene_from_dict (mesh files
    relative to base_dir) is the Scene load_scene makes of the file (path aside)."""
    path = scenes_dir() / f"{name}.toml"
    data = tomllib.loads(path.read_text())
    assert mgl_gi.scene_from_dict(data, base_dir=path.parent) == replace(mgl_gi.load_scene(path), path=None)


def test_dict_takes_python_types():
    """Tuples, NumPy arrays and NumPy scalars where TOML has arrays and numbers: the same scene."""
    listed = {"camera": {"position": [0.0, 1.0, 3.0], "look_at": [0.0, 1.0, 0.0]},
              "materials": {"m": {"albedo": [0.5, 0.5, 0.5]}},
              "objects": [{"shape": "sphere", "center": [0.0, 1.0, 0.0], "radius": 0.5, "material": "m"}]}
    typed = {"camera": {"position": (0.0, 1.0, 3.0), "look_at": np.array([0.0, 1.0, 0.0])},
             "materials": {"m": {"albedo": np.full(3, 0.5, np.float32)}},
             "objects": ({"shape": "sphere", "center": np.zeros(3) + [0, 1, 0], "radius": np.float64(0.5),
                          "material": "m"},)}
    assert mgl_gi.scene_from_dict(typed) == mgl_gi.scene_from_dict(listed)


@pytest.mark.parametrize("name", sorted(p.name for p in BROKEN.glob("*.toml") if p.name != "bad_toml.toml"))
def test_dict_errors_are_the_file_errors(name):
    """Each broken scene file (bar the one that is not TOML) as a dict: the same one line, the
    file's name replaced by <dict>."""
    path = BROKEN / name
    with pytest.raises(SceneError) as from_file:
        mgl_gi.load_scene(path)
    with pytest.raises(SceneError) as from_dict:
        mgl_gi.scene_from_dict(tomllib.loads(path.read_text()), base_dir=BROKEN)
    assert str(from_dict.value) == str(from_file.value).replace(str(path), "<dict>", 1)
    assert "\n" not in str(from_dict.value)


def test_dict_mesh_key_is_checked():
    with pytest.raises(SceneError, match=r"^<dict>: objects\[0\]\.mesh: expected a mesh from mgl_gi.mesh_from_arrays"):
        mgl_gi.scene_from_dict({"objects": [{"shape": "mesh", "mesh": "box.obj"}]})
    quad = mgl_gi.mesh_from_arrays([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 2]])
    with pytest.raises(SceneError, match=r"objects\[0\]\.file: expected either file or mesh"):
        mgl_gi.scene_from_dict({"objects": [{"shape": "mesh", "mesh": quad, "file": "x.obj"}]})
    with pytest.raises(MglGiError, match=r"^mesh: faces: indices must lie in 0\.\.2"):
        mgl_gi.mesh_from_arrays([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 3]], name="mesh")
    with pytest.raises(MglGiError, match=r"colors: expected one per vertex"):
        mgl_gi.mesh_from_arrays([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 2]], colors=[[1, 0, 0]])
    with pytest.raises(MglGiError, match=r"faces: expected integer vertex indices"):
        mgl_gi.mesh_from_arrays([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 2.5]])


def test_mesh_from_arrays_renders_like_the_quad(gl_ctx):
    """A floor quad given as two triangles of arrays, with uint8 sRGB vertex colours (their
    sRGB-decoded mean becomes its base colour), renders as the analytic quad with that albedo.
    Tolerance: 1e-4 relative per pixel (direct light of a delta sun: no noise; the two
    intersection routines differ in the last float32 bits) on all but 2% of the pixels
    (the triangles' shared diagonal and the quad's rim)."""
    rgb8 = np.array([180, 180, 180], np.uint8)
    albedo = float(mgl_gi.io.srgb_decode(np.array([180], np.uint8))[0])
    toml = tomllib.loads(BASE.format(r=albedo, g=albedo, b=albedo).replace("specular = 0.0", "")
                         + FLOOR_QUAD.replace('"floor"', '"part"'))   # the mesh's default material: specular 0.04
    v = np.array([[-1.0, 0.0, 1.0], [1.0, 0.0, 1.0], [1.0, 0.0, -1.0], [-1.0, 0.0, -1.0]])
    quad = mgl_gi.mesh_from_arrays(v, [[0, 1, 2], [0, 2, 3]], colors=np.tile(rgb8, (4, 1)))
    assert quad.base_color == pytest.approx((albedo,) * 3)
    d = dict(toml, objects=[{"shape": "mesh", "mesh": quad}])
    a, b = _render(mgl_gi.scene_from_dict(d), gl_ctx), _render(mgl_gi.scene_from_dict(toml), gl_ctx)
    both, ok = _close_where_covered(a, b, 1e-4, 0.02)
    assert both.sum() > 0.3 * both.size
    assert ok[both].mean() >= 0.98, ok[both].mean()


def _primitive_scene():
    """A trimesh scene of primitives: a floor (two triangles) and a box rotated 30 degrees about
    +Y and moved by its node transform, with a glTF-style base colour."""
    floor = trimesh.Trimesh([[-1.0, 0.0, 1.0], [1.0, 0.0, 1.0], [1.0, 0.0, -1.0], [-1.0, 0.0, -1.0]],
                            [[0, 1, 2], [0, 2, 3]], process=False)
    floor.visual = trimesh.visual.TextureVisuals(         # glTF's metallic default is 1: say 0
        material=trimesh.visual.material.PBRMaterial(baseColorFactor=[0.7, 0.7, 0.7, 1.0], metallicFactor=0.0))
    box = trimesh.creation.box(extents=(0.6, 0.4, 0.5))
    box.visual = trimesh.visual.TextureVisuals(
        material=trimesh.visual.material.PBRMaterial(baseColorFactor=[c / 255 for c in COLOR8] + [1.0],
                                                     metallicFactor=0.0))
    s = trimesh.Scene()
    s.add_geometry(floor, node_name="floor")
    pose = trimesh.transformations.rotation_matrix(np.radians(30.0), [0, 1, 0])
    pose[:3, 3] = (0.1, 0.2, -0.1)
    s.add_geometry(box, node_name="box", transform=pose)
    return s


def test_trimesh_primitive_scene_renders_like_the_equivalent_toml(gl_ctx):
    """scene_from_trimesh of the primitive scene (the box placed by its node transform, each part
    with its own glTF metallic-roughness material) with the file's camera, sun and black sky
    against a TOML of an analytic box and quad with the same two materials: the albedo buffer
    holds each part's colour (to 1e-6: the same 8-bit factors), and the image agrees to 1e-4
    relative per pixel (a delta sun, one bounce: no noise) on all but 3% of the covered pixels
    (edges, where the box's slab test and the triangles' watertight test round apart), coverage
    differing on at most 2% of the pixels."""
    floor8, box8 = 178 / 255, [c / 255 for c in COLOR8]
    toml = tomllib.loads(BASE.replace("specular = 0.0\n", "").format(r=box8[0], g=box8[1], b=box8[2])
                         .replace("albedo = [0.7, 0.7, 0.7]", f"albedo = [{floor8}, {floor8}, {floor8}]"))
    s = _primitive_scene()
    cam = toml["camera"]
    ours = mgl_gi.scene_from_trimesh(s, camera=mgl_gi.Camera(cam["position"], cam["look_at"], fov_y=cam["fov_y"]),
                                     lights=toml["lights"], environment=(0, 0, 0), render=toml["render"])
    a = _render(ours, gl_ctx)
    b = _render(mgl_gi.scene_from_dict(dict(toml, objects=[tomllib.loads(FLOOR_QUAD)["objects"][0],
                                                          tomllib.loads(BOX)["objects"][0]])), gl_ctx)
    both, ok = _close_where_covered(a, b, 1e-4, 0.02)
    assert both.sum() > 0.3 * both.size
    assert ok[both].mean() >= 0.97, ok[both].mean()
    same_albedo = np.all(np.abs(a["albedo"] - b["albedo"]) <= 1e-6, axis=-1)
    assert same_albedo[both].mean() >= 0.97
    assert len(np.unique(np.round(a["albedo"][both], 4), axis=0)) == 2      # two parts, two colours


def test_trimesh_defaults_frame_the_bounds_under_a_sky(gl_ctx):
    """With no camera and no environment: every corner of the scene's bounds projects inside
    the image, the scene covers a part of it (over 5% of the pixels: the bounding sphere of a
    flat floor seen at 20 degrees of elevation leaves much sky), and the default sky
    (radiance 1) lights it (no lights given) and shows where nothing is hit."""
    s = _primitive_scene()
    scene = mgl_gi.scene_from_trimesh(s, render={"width": 64, "height": 48})
    assert scene.environment.radiance == (1.0, 1.0, 1.0) and not scene.lights
    state = scene.camera.at(0)
    forward, right, up, t = camera_basis(state)
    lo, hi = s.bounds
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    d = corners - state.position
    z = d @ forward
    assert np.all(z > 0)
    assert np.all(np.abs(d @ right / (z * t * 64 / 48)) < 1) and np.all(np.abs(d @ up / (z * t)) < 1)
    out = _render(scene, gl_ctx)
    covered = out["object_id"] >= 0
    assert 0.05 < covered.mean() < 1.0
    np.testing.assert_allclose(out["color"][~covered], 1.0, rtol=1e-6)   # the sky seen directly
    assert out["color"][covered].mean() > 0.1


def test_trimesh_scene_camera_and_pose():
    """A trimesh scene's own camera is used when none is given; a 4x4 pose is an OpenGL camera."""
    s = _primitive_scene()
    pose = np.eye(4)
    pose[:3, 3] = (0.0, 0.5, 3.0)
    s.camera_transform = pose
    s.camera.fov = (50.0, 40.0)
    cam = mgl_gi.scene_from_trimesh(s).camera
    assert cam.position == (0.0, 0.5, 3.0) and cam.fov_y == pytest.approx(40.0)
    np.testing.assert_allclose(cam.look_at, (0.0, 0.5, 2.0))
    posed = mgl_gi.scene_from_trimesh(trimesh.creation.box(), camera=pose).camera
    assert posed.position == (0.0, 0.5, 3.0) and posed.fov_y == 45.0
    with pytest.raises(MglGiError, match="scene_from_trimesh: expected a trimesh"):
        mgl_gi.scene_from_trimesh("model.glb")
    with pytest.raises(SceneError, match=r"<dict>: lights\[0\]\.kind"):
        mgl_gi.scene_from_trimesh(trimesh.creation.box(), lights=[{"kind": "spot"}])
