"""Reading meshes through trimesh (no GL): formats, placement, colours, normals, errors."""
from __future__ import annotations

import math

import numpy as np
import pytest
import trimesh

import mgl_gi
from mgl_gi.errors import SceneError
from mgl_gi.scene import model as m
from mgl_gi.scene.gpu import pack_scene
from mgl_gi.scene.mesh import MeshError, load_mesh_file, mesh_geometry

SCENE = """
[camera]
position = [0.0, 1.0, 3.0]
look_at = [0.0, 0.5, 0.0]
[materials.white]
albedo = [0.5, 0.5, 0.5]
[[objects]]
shape = "mesh"
file = "{file}"
{extra}
"""


def _scene(tmp_path, file, extra=""):
    p = tmp_path / "scene.toml"
    p.write_text(SCENE.format(file=file, extra=extra))
    return p


def _sorted_triangles(tri):
    """Triangles as a canonical set (each one's vertices sorted, then all sorted)."""
    t = np.round(np.asarray(tri, np.float64), 5)
    t = np.sort(t.view([("", t.dtype)] * 3).reshape(len(t), 3), axis=1).view(np.float64).reshape(len(t), 9)
    return t[np.lexsort(t.T[::-1])]


@pytest.mark.parametrize("case, ext, normals", [(0, "obj", True), (1, "ply", True), (2, "stl", False),
                                                (3, "glb", True)])
def test_formats_give_the_same_triangles(tmp_path, case, ext, normals):
    """An icosphere written as OBJ, PLY, STL and GLB reads back as the same triangles;
    vertex normals come through where the format carries them (STL has none)."""
    sphere = trimesh.creation.icosphere(2)
    f = tmp_path / f"s.{ext}"
    kwargs = {"obj": {"include_normals": True}, "ply": {"vertex_normal": True}, "stl": {},
              "glb": {"include_normals": True}}[ext]
    sphere.export(f, **kwargs)
    data = load_mesh_file(f)
    assert data.num_triangles == 320
    np.testing.assert_allclose(_sorted_triangles(data.vertices[data.faces]),
                               _sorted_triangles(sphere.triangles), atol=1e-5)   # text formats: ~7 digits
    assert (data.normals is not None) == normals
    if normals:   # unit, and nearly radial: trimesh's area-weighted normals of this icosphere
        #           deviate from the radial direction by less than 0.01
        np.testing.assert_allclose(np.linalg.norm(data.normals, axis=1), 1.0, atol=1e-5)
        np.testing.assert_allclose(data.normals, data.vertices / np.linalg.norm(data.vertices, axis=1)[:, None],
                                   atol=0.01)


def test_placement_scale_rotate_translate(tmp_path):
    """p_world = translate + R_y(rotate_y) (scale p), with rotate_y right-handed about +Y as for boxes."""
    tri = trimesh.Trimesh([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]], [[0, 1, 2]], process=False)
    f = tmp_path / "t.ply"
    tri.export(f)
    obj = m.Mesh("", str(f), translate=(1.0, 2.0, 3.0), scale=2.0, rotate_y=90.0)
    g = mesh_geometry(obj)
    # R_y(90): x -> -z, z -> x (as rotate_y() in intersect.glsl: (c x + s z, y, -s x + c z)).
    expected = np.array([[1.0, 2.0, 1.0], [1.0, 4.0, 3.0], [3.0, 2.0, 3.0]])
    np.testing.assert_allclose(_sorted_triangles(g.triangles), _sorted_triangles(expected[None]), atol=1e-6)


def test_glb_node_transforms_are_applied(tmp_path):
    """A GLB whose mesh hangs under a translated node comes out translated."""
    s = trimesh.Scene()
    s.add_geometry(trimesh.creation.box(extents=(1, 1, 1)), transform=trimesh.transformations.translation_matrix([5, 0, 0]))
    f = tmp_path / "n.glb"
    s.export(f)
    data = load_mesh_file(f)
    np.testing.assert_allclose(data.vertices.mean(axis=0), [5, 0, 0], atol=1e-6)


@pytest.mark.parametrize("case", [0, 1, 2, 3, 4])
def test_base_colour(tmp_path, case):
    """The file's base colour, linear: glTF factor as is, OBJ Kd as is, 8-bit PLY colours
    sRGB-decoded; none at all gives None. (8-bit storage in trimesh: tolerance 1/255.)"""
    mesh = trimesh.creation.icosphere(1)
    if case == 0:
        mesh.visual = trimesh.visual.TextureVisuals(material=trimesh.visual.material.PBRMaterial(
            baseColorFactor=[0.2, 0.4, 0.6, 1.0]))
        f, expected = tmp_path / "c.glb", (0.2, 0.4, 0.6)
    elif case == 1:
        mesh.visual = trimesh.visual.TextureVisuals(material=trimesh.visual.material.SimpleMaterial(
            diffuse=[51, 102, 153, 255]))
        f, expected = tmp_path / "c.obj", (0.2, 0.4, 0.6)
    elif case == 2:
        mesh.visual.face_colors = [188, 188, 188, 255]            # sRGB 188 = linear 0.5
        f, expected = tmp_path / "c.ply", (0.5, 0.5, 0.5)
    elif case == 3:
        f, expected = tmp_path / "c.stl", None
    else:
        f, expected = tmp_path / "c.ply", None
    mesh.export(f)
    col = load_mesh_file(f).base_color
    if expected is None:
        assert col is None
    else:
        np.testing.assert_allclose(col, expected, atol=1.0 / 255.0)


def test_scene_material_or_file_colour(tmp_path):
    """A mesh without `material` gets its own material: the file's colour on the defaults."""
    mesh = trimesh.creation.icosphere(1)
    mesh.visual = trimesh.visual.TextureVisuals(material=trimesh.visual.material.PBRMaterial(
        baseColorFactor=[0.25, 0.5, 0.75, 1.0]))
    mesh.export(tmp_path / "c.glb")
    own = pack_scene(mgl_gi.load_scene(_scene(tmp_path, "c.glb")))
    mat = own.materials[own.objects[0]["info"][1]]
    np.testing.assert_allclose(mat["albedo_roughness"], [0.25, 0.5, 0.75, 1.0], atol=1 / 255)
    named = pack_scene(mgl_gi.load_scene(_scene(tmp_path, "c.glb", 'material = "white"')))
    assert named.objects[0]["info"][1] == 0


def test_degenerate_triangles_are_dropped(tmp_path):
    """Zero-area triangles (a repeated vertex, three collinear vertices) never reach the BVH."""
    v = [[0, 0, 0], [1, 0, 0], [0, 1, 0], [2, 0, 0], [3, 0, 0]]
    faces = [[0, 1, 2], [0, 0, 1], [0, 1, 3], [1, 3, 4]]
    f = tmp_path / "d.ply"
    trimesh.Trimesh(v, faces, process=False).export(f)
    g = mesh_geometry(m.Mesh("", str(f)))
    assert len(g.triangles) == 1 and g.num_dropped == 3


def _write(path, text):
    path.write_text(text)
    return path.name


@pytest.mark.parametrize("case, name, content, fragment", [
    (0, "missing.obj", None, "an existing mesh file"),
    (1, "garbage.ply", "this is not a ply file\n", "cannot read the mesh file"),
    (2, "empty.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\n", "no triangles"),
    (3, "nan.obj", "v 0 0 0\nv nan 0 0\nv 0 1 0\nf 1 2 3\n", "NaN"),
    (4, "mesh.xyz", "1 2 3\n", "not a mesh format")])
def test_bad_mesh_files_give_one_line(tmp_path, case, name, content, fragment):
    """Missing, unreadable, faceless and NaN meshes: one SceneError line naming the key and the file."""
    if content is not None:
        _write(tmp_path / name, content)
    with pytest.raises(SceneError) as info:
        mgl_gi.load_scene(_scene(tmp_path, name))
    msg = str(info.value)
    assert "\n" not in msg
    assert "objects[0].file" in msg and name in msg and fragment in msg, msg


def test_mesh_error_outside_the_loader_names_the_file(tmp_path):
    """A scene built in Python (no loader) still gets one line naming the file."""
    f = tmp_path / "e.obj"
    f.write_text("v 0 0 0\n")
    with pytest.raises(MeshError, match=r"e\.obj: the file holds no triangles"):
        mesh_geometry(m.Mesh("", str(f)))


def test_packed_mesh_layout(tmp_path):
    """The std430 records the shader reads: per-mesh root, object and material; leaf ranges in bounds."""
    trimesh.creation.icosphere(2).export(tmp_path / "s.ply")
    packed = pack_scene(mgl_gi.load_scene(_scene(tmp_path, "s.ply", 'material = "white"\nvelocity = [0.1, 0, 0]')),
                        frame=2.0)
    assert packed.num_meshes == 1
    inst = packed.meshes[0]
    np.testing.assert_allclose(inst["offset"][:3], [0.2, 0.0, 0.0], atol=1e-7)
    assert tuple(inst["info"][:3]) == (0, 0, 0)                 # root node 0, object 0, material 0
    nodes, tris = packed.mesh_data.nodes, packed.mesh_data.triangles
    leaves = nodes[nodes["count"] > 0]
    assert leaves["count"].sum() == len(tris) == 320
    assert (leaves["left_first"] + leaves["count"]).max() == len(tris)
    assert math.isclose(packed.mesh_uniforms()["u_mesh_bounds_min"][0], -1.0 + 0.2, abs_tol=1e-5)
