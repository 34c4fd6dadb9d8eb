"""Meshes on the GPU: BVH hits against the NumPy reference, watertightness, the rasterized
prepass against the ray-traced one, depth against pyrender, a tessellated sphere against the
analytic one, and pass selection (no BVH code without meshes)."""
from __future__ import annotations

import os
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest
import trimesh

import mgl_gi
from mgl_gi.gl.raycast import RayCaster
from mgl_gi.passes.prepass import Prepass
from mgl_gi.resources import builtin_scene
from mgl_gi.scene.bvh import intersect_watertight
from mgl_gi.scene.gpu import camera_basis, pack_scene
from mgl_gi.scene.mesh import mesh_geometry

from conftest import missing
from scenes import mesh_object, mesh_scene_toml


def _scene(tmp_path, objects, w=64, h=48, name="scene.toml"):
    p = tmp_path / name
    p.write_text(mesh_scene_toml(objects, w, h))
    return mgl_gi.load_scene(p)


def _sphere_file(tmp_path, subdivisions, name="sphere.ply"):
    f = tmp_path / name
    trimesh.creation.icosphere(subdivisions, radius=1.0).export(f, vertex_normal=True)
    return f.name


def _mesh(file, translate=(0.0, 0.5, 0.0), scale=0.5, rotate_y=0.0, velocity=(0.0, 0.0, 0.0)):
    return mesh_object(file, translate, scale, rotate_y, velocity)


def _render(scene, gl_ctx, mesh_primary="raster", frame=0):
    # pixel centres (no frame jitter): the jittered hybrid is tests/test_jitter.py's
    r = mgl_gi.Renderer(scene, ctx=gl_ctx, frame_jitter=False)
    r.pipeline.passes[0] = Prepass(Prepass.Params(mesh_primary=mesh_primary))
    out = r.render(frame=frame, aovs=("depth", "normal", "object_id", "motion", "position", "albedo"))
    out["geo_normal"] = r.pipeline.read("geo_normal")[..., :3] if "geo_normal" in r.pipeline.buffers else None
    r.release()
    return out


def _blob_scene(tmp_path, **kw):
    blob = os.path.relpath(builtin_scene("mesh_cornell").parent / "meshes" / "blob.ply", tmp_path)
    return _scene(tmp_path, _mesh(blob, translate=(0.1, 0.45, -0.1), scale=0.4, rotate_y=30.0, **kw))


def test_gpu_hits_match_the_numpy_reference(gl_ctx, tmp_path):
    """Random rays against a 5120-triangle mesh (and the floor): the shader's closest hits equal
    the brute-force float64 reference. Tolerances: t to 2e-5 relative (float32 arithmetic on
    coordinates of size ~1: a few ulps, times the conditioning of near-grazing rays); at most
    0.5% of the rays may disagree on hit or miss (grazing rays along a silhouette, where float32
    and float64 round to different sides)."""
    scene = _blob_scene(tmp_path)
    rc = RayCaster(gl_ctx, scene)
    rng = np.random.default_rng(7)
    n = 2000
    o = np.where(rng.random((n, 1)) < 0.5, rng.normal(size=(n, 3)) * 0.05 + [0.1, 0.45, -0.1],
                 rng.normal(size=(n, 3)) * 1.5 + [0.0, 1.5, 0.0]).astype(np.float32)
    target = (rng.normal(size=(n, 3)) * 0.35 + [0.1, 0.45, -0.1]).astype(np.float32)
    d = (target - o).astype(np.float64)
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    d = d.astype(np.float32)
    hits = rc.trace(o, d)
    g = mesh_geometry(scene.objects[1])
    tri = g.triangles
    t_ref, i_ref, _ = intersect_watertight(o, d, tri[:, 0], tri[:, 1], tri[:, 2])
    with np.errstate(divide="ignore", invalid="ignore"):
        t_floor = np.where(d[:, 1] != 0, -o[:, 1].astype(np.float64) / d[:, 1], np.inf)   # two-sided plane
    t_floor[t_floor <= 0] = np.inf
    obj_ref = np.where(np.isinf(t_ref) & np.isinf(t_floor), -1, np.where(t_ref <= t_floor, 1, 0))
    t_ref = np.minimum(t_ref, t_floor)
    agree = (hits["object"] == obj_ref)
    assert np.count_nonzero(~agree) <= 0.005 * n, f"{np.count_nonzero(~agree)} of {n} rays disagree"
    mesh_hits = agree & (obj_ref == 1)
    assert mesh_hits.sum() > 0.3 * n
    np.testing.assert_allclose(hits["t"][mesh_hits], t_ref[mesh_hits], rtol=2e-5)
    # Geometric normals: the reference triangle's (winding) normal, where no neighbour ties.
    e = np.cross(tri[i_ref[mesh_hits], 1] - tri[i_ref[mesh_hits], 0], tri[i_ref[mesh_hits], 2] - tri[i_ref[mesh_hits], 0])
    e /= np.linalg.norm(e, axis=1, keepdims=True)
    close = np.linalg.norm(hits["normal"][mesh_hits] - e, axis=1) < 1e-4
    assert close.mean() > 0.99
    # Any-hit queries (shadow rays) agree with closest-hit ones on whether something is there.
    shadow = rc.trace(o, d, any_hit=True)
    assert np.array_equal(np.isfinite(shadow["t"]), np.isfinite(hits["t"]))
    rc.release()


@pytest.mark.parametrize("case", [0, 1])
def test_no_ray_leaks_through_shared_edges_or_vertices(gl_ctx, tmp_path, case):
    """Rays aimed exactly at vertices and edge midpoints (of the float32 world triangles): all
    hit. Case 0: from inside a closed, rotated and scaled icosphere. Case 1: from above onto a
    flat grid of triangles (a plain Moller-Trumbore test with a strict inside test misses
    some of these)."""
    if case == 0:
        f = _sphere_file(tmp_path, 2)
        scene = _scene(tmp_path, _mesh(f, translate=(0.3, 1.1, -0.2), scale=0.7, rotate_y=33.0))
    else:
        x, z = np.meshgrid(np.linspace(-1, 1, 9), np.linspace(-1, 1, 9))
        v = np.stack([x.ravel(), np.full(x.size, 0.3), z.ravel()], axis=1)
        i = np.arange(81).reshape(9, 9)
        faces = np.concatenate([np.stack([i[:-1, :-1], i[1:, :-1], i[:-1, 1:]], -1).reshape(-1, 3),
                                np.stack([i[1:, :-1], i[1:, 1:], i[:-1, 1:]], -1).reshape(-1, 3)])
        grid = trimesh.Trimesh(v, faces, process=False)
        grid.export(tmp_path / "grid.ply")
        scene = _scene(tmp_path, _mesh("grid.ply", translate=(0.0, 0.0, 0.0), scale=1.0, rotate_y=17.0))
    g = mesh_geometry(scene.objects[1])
    tri = g.triangles
    verts = tri.reshape(-1, 3)
    mids = np.concatenate([0.5 * (tri[:, a] + tri[:, b]) for a, b in ((0, 1), (1, 2), (2, 0))])
    targets = np.concatenate([verts, mids]).astype(np.float32)
    if case == 0:
        origin = np.float32([0.3, 1.1, -0.2]) + np.float32([0.011, -0.013, 0.007])
    else:
        origin = np.float32([0.05, 2.0, 0.1])
        c, s_ = np.cos(np.radians(17.0)), np.sin(np.radians(17.0))
        local_x, local_z = c * targets[:, 0] - s_ * targets[:, 2], s_ * targets[:, 0] + c * targets[:, 2]
        inside = (np.abs(local_x) < 0.99) & (np.abs(local_z) < 0.99)     # not the rim: it may be missed
        targets = targets[inside]
    o = np.tile(origin, (len(targets), 1))
    hits = RayCaster(gl_ctx, scene).trace(o, targets - o)
    assert np.all(hits["object"] == 1), f"{np.count_nonzero(hits['object'] != 1)} of {len(o)} rays leaked"


def test_rasterized_and_ray_traced_prepass_agree(gl_ctx, tmp_path):
    """The hybrid (meshes rasterized, merged by depth with the rays of the other shapes) gives
    the G-buffer the all-rays prepass gives, on the mesh Cornell box (quads, a quad light, two
    meshes, one moving). Tolerances: object ids may differ on 0.5% of the pixels (edge pixels
    where the rasterizer's fill rule and the watertight ray test pick different sides);
    elsewhere depth to 1e-5 relative, normals to 1e-3 (both resolve the same triangle with
    float32 arithmetic, by different formulas), motion to 1e-3 pixels."""
    scene = mgl_gi.load_scene(builtin_scene("mesh_cornell"))
    moving = replace(scene.objects[5], velocity=(0.02, 0.0, 0.01))
    scene = replace(scene, objects=scene.objects[:5] + (moving,) + scene.objects[6:]).with_render(width=64, height=48)
    a = _render(scene, gl_ctx, "raster", frame=1)
    b = _render(scene, gl_ctx, "ray", frame=1)
    same = a["object_id"] == b["object_id"]
    assert same.mean() >= 0.995, f"{np.count_nonzero(~same)} pixels differ"
    assert set(np.unique(a["object_id"])) >= {5.0, 6.0}          # both meshes are in view
    hit = same & (a["object_id"] >= 0)
    np.testing.assert_allclose(a["depth"][hit], b["depth"][hit], rtol=1e-5)
    np.testing.assert_allclose(a["normal"][hit], b["normal"][hit], atol=1e-3)
    np.testing.assert_allclose(a["geo_normal"][hit], b["geo_normal"][hit], atol=2e-3)   # half floats
    np.testing.assert_allclose(a["motion"][hit], b["motion"][hit], atol=1e-3)
    np.testing.assert_allclose(a["albedo"][hit], b["albedo"][hit], atol=0)


_PYRENDER = r"""
import os, sys
os.environ["PYOPENGL_PLATFORM"] = "egl"
import numpy as np, trimesh, pyrender
d = np.load(sys.argv[1])
scene = pyrender.Scene()
mat = pyrender.MetallicRoughnessMaterial(doubleSided=True)
node = scene.add(pyrender.Mesh.from_trimesh(trimesh.Trimesh(d["vertices"], d["faces"], process=False),
                                           material=mat, smooth=False))
w, h = (int(x) for x in d["size"])
cam = pyrender.PerspectiveCamera(yfov=float(d["yfov"]), aspectRatio=w / h, znear=float(d["znear"]), zfar=float(d["zfar"]))
scene.add(cam, pose=d["pose"])
r = pyrender.OffscreenRenderer(w, h)
# SEG turns multisampling off: pyrender otherwise renders depth into a 4x MSAA buffer and
# blits one sample, which is not at the pixel centre.
flags = pyrender.RenderFlags.DEPTH_ONLY | pyrender.RenderFlags.SEG
np.save(sys.argv[2], r.render(scene, flags=flags, seg_node_map={node: (255, 255, 255)}))
r.delete()
"""


def _pyrender_depth(tmp_path, tri, state, w, h):
    forward, right, up, _ = camera_basis(state)
    pose = np.eye(4)
    pose[:3, 0], pose[:3, 1], pose[:3, 2], pose[:3, 3] = right, up, -forward, state.position
    np.savez(tmp_path / "in.npz", vertices=tri.reshape(-1, 3), faces=np.arange(tri.size // 3).reshape(-1, 3),
             size=[w, h], yfov=np.radians(state.fov_y), znear=0.1, zfar=20.0, pose=pose)
    script = tmp_path / "pyrender_depth.py"
    script.write_text(_PYRENDER)
    env = dict(os.environ, PYOPENGL_PLATFORM="egl")
    res = subprocess.run([sys.executable, str(script), str(tmp_path / "in.npz"), str(tmp_path / "out.npy")],
                         capture_output=True, text=True, env=env, timeout=120)
    if res.returncode != 0:
        last = (res.stderr.strip().splitlines() or ["?"])[-1]
        if "No module named" in last:
            missing(f"pyrender is not installed: {last}")
        raise AssertionError(f"pyrender failed: {last}")
    return np.load(tmp_path / "out.npy")


def test_depth_agrees_with_pyrender(gl_ctx, tmp_path):
    """The prepass depth of a mesh scene, rasterized and ray traced, against pyrender's
    offscreen (EGL) depth for the same triangles and camera. Tolerances: 1e-4 relative on
    pixels away from silhouettes (pyrender's 24-bit depth with znear 0.1 resolves ~1e-5
    relative at these distances: 10x margin); at most 1% of the pixels may differ in coverage
    (silhouette pixels, where fill rules may differ)."""
    scene = replace(_blob_scene(tmp_path), objects=_blob_scene(tmp_path).objects[1:])    # the mesh only
    w, h = scene.render.width, scene.render.height
    tri = mesh_geometry(scene.objects[0]).triangles
    ref = _pyrender_depth(tmp_path, tri, scene.camera.at(0), w, h)
    for mode in ("raster", "ray"):
        ours = _render(scene, gl_ctx, mode)["depth"]
        cov_a, cov_b = ours > 0, ref > 0
        assert cov_a.sum() > 200
        assert np.count_nonzero(cov_a != cov_b) <= 0.01 * w * h, mode
        # Away from silhouettes: pixels whose 3x3 neighbourhood is covered in both.
        pad = np.pad(cov_a & cov_b, 1)
        interior = np.all([pad[1 + dy:1 + dy + h, 1 + dx:1 + dx + w] for dy in (-1, 0, 1) for dx in (-1, 0, 1)],
                          axis=0)
        np.testing.assert_allclose(ours[interior], ref[interior], rtol=1e-4, err_msg=mode)


def test_tessellated_sphere_renders_like_the_analytic_sphere(gl_ctx, tmp_path):
    """An icosphere of 5120 triangles with smooth normals against the analytic sphere it
    approximates, in a directly lit scene (a delta sun, one bounce: no sampling noise), through
    the whole pipeline (shadow rays go through the BVH). The faces lie inside the sphere by at
    most r (1 - cos 2.3 deg) = 4e-4 m (r = 0.5): depth to 1.5e-3 m where the surface faces the
    camera (n.v > 0.5); normals to 0.02; coverage may differ on silhouette pixels (2%); the
    image to 2% mean absolute difference of its mean."""
    f = _sphere_file(tmp_path, 4)
    a = _render(_scene(tmp_path, _mesh(f), name="m.toml"), gl_ctx)
    sphere = '[[objects]]\nshape = "sphere"\ncenter = [0.0, 0.5, 0.0]\nradius = 0.5\nmaterial = "white"\n'
    b = _render(_scene(tmp_path, sphere, name="s.toml"), gl_ctx)
    sa, sb = a["object_id"] == 1, b["object_id"] == 1
    assert sb.sum() > 300
    assert np.count_nonzero(sa != sb) <= 0.02 * sb.sum()
    both = sa & sb
    cam = np.array([0.3, 1.1, 2.6])
    view = cam - b["position"]
    view /= np.linalg.norm(view, axis=-1, keepdims=True)
    facing = both & (np.einsum("...k,...k->...", b["normal"], view) > 0.5)
    assert np.max(np.abs(a["depth"][facing] - b["depth"][facing])) < 1.5e-3
    assert np.quantile(np.linalg.norm(a["normal"][both] - b["normal"][both], axis=-1), 0.99) < 0.02
    diff = np.abs(a["color"] - b["color"]).mean() / b["color"].mean()
    assert diff < 0.02, diff


def test_mesh_motion_vectors_match_the_analytic_sphere(gl_ctx, tmp_path):
    """A moving mesh's motion vectors (current minus previous pixel) equal those of an analytic
    sphere with the same velocity, to 0.02 pixels (their surfaces differ by < 4e-4 m)."""
    f = _sphere_file(tmp_path, 3)
    v = (0.05, 0.02, -0.03)
    a = _render(_scene(tmp_path, _mesh(f, velocity=v), name="m.toml"), gl_ctx, frame=2)
    sphere = (f'[[objects]]\nshape = "sphere"\ncenter = [0.0, 0.5, 0.0]\nradius = 0.5\nmaterial = "white"\n'
              f'velocity = {list(v)}\n')
    b = _render(_scene(tmp_path, sphere, name="s.toml"), gl_ctx, frame=2)
    both = (a["object_id"] == 1) & (b["object_id"] == 1)
    assert both.sum() > 200
    assert np.abs(b["motion"][both]).max() > 0.5                 # it does move on screen
    assert np.quantile(np.abs(a["motion"][both] - b["motion"][both]), 0.99) < 0.02


def test_no_bvh_code_is_compiled_without_meshes(gl_ctx, tmp_path):
    """Pass selection by #define: the Cornell box (no meshes) compiles its shaders without
    HAS_MESH, so no BVH code is live in them (no active BVH uniform) and no raster prepass is
    drawn; a mesh scene compiles both."""
    def compiled(renderer):
        return list(renderer.pipeline.shaders._programs.values())

    plain = mgl_gi.load_scene(builtin_scene("cornell")).with_render(width=16, height=16)
    r = mgl_gi.Renderer(plain, ctx=gl_ctx)
    r.render()
    programs = compiled(r)
    assert programs and not any("#define HAS_MESH" in p.source for p in programs)
    assert not any("u_num_meshes" in p._members for p in programs)
    assert r.pipeline.passes[0]._raster is None
    r.release()
    meshy = mgl_gi.Renderer(_blob_scene(tmp_path).with_render(width=16, height=16), ctx=gl_ctx)
    meshy.pipeline.passes[0] = Prepass(Prepass.Params(mesh_primary="raster"))
    meshy.render()
    assert all("#define HAS_MESH" in p.source for p in compiled(meshy))
    assert any("u_num_meshes" in p._members for p in compiled(meshy))
    assert meshy.pipeline.passes[0]._raster is not None
    meshy.release()


def test_mesh_scene_file_renders(gl_ctx):
    """scenes/mesh_cornell.toml: both meshes visible, the torus with its file's base colour
    (linear glTF factor 0.85, 0.45, 0.12 stored as 8 bits: 1/255), every pixel finite."""
    scene = mgl_gi.load_scene(builtin_scene("mesh_cornell")).with_render(width=48, height=36)
    r = mgl_gi.Renderer(scene, ctx=gl_ctx)
    out = r.render()
    assert np.all(np.isfinite(out["color"]))
    ids = out["object_id"]
    assert np.count_nonzero(ids == 5) > 20 and np.count_nonzero(ids == 6) > 20
    np.testing.assert_allclose(out["albedo"][ids == 6][0], [0.85, 0.45, 0.12], atol=1 / 255)
    r.release()


@pytest.mark.parametrize("case, size, rasterized", [(0, (128, 96), True), (1, (32, 16), False)])
def test_auto_primary_rasterizes_only_small_meshes(gl_ctx, tmp_path, case, size, rasterized):
    """mesh_primary "auto" (the default) rasterizes while the meshes have at most 0.7 triangles
    per pixel (where tools/bench_bvh.py found the rasterizer faster) and traces the BVH beyond."""
    scene = _blob_scene(tmp_path).with_render(width=size[0], height=size[1])   # 5120 triangles
    r = mgl_gi.Renderer(scene, ctx=gl_ctx)
    assert r.pipeline.passes[0].params.mesh_primary == "auto"
    r.render()
    assert (r.pipeline.passes[0]._raster is not None) == rasterized
    r.release()


def test_every_gbuffer_sampler_of_a_mesh_scene_is_bound(gl_ctx, tmp_path):
    """Each pass binds every G-buffer image its compiled shader samples (a sampler left unbound
    would silently read texture unit 0; the pass contract refuses to dispatch then, so the
    render itself is the check): geo_normal reaches the path tracer with meshes, declared."""
    r = mgl_gi.Renderer(_blob_scene(tmp_path).with_render(width=16, height=16), ctx=gl_ctx)
    r.render()
    pathtrace = next(p for p in r.pipeline.passes if p.name == "pathtrace")
    assert "geo_normal" in pathtrace.reflect(r.pipeline.features, r.pipeline.settings).reads
    assert "u_geo_normal" in r.pipeline.shaders.get("pathtrace.glsl", {
        **r.pipeline.features.defines(), "PRIMARY_FROM_GBUFFER": 1}).samplers
    r.release()
