"""Stage 1 (prepass) on the GL side against its NumPy oracle, and the G-buffer's conventions.

Images are 64 x 36 (a 16:9 frame small enough for llvmpipe). The oracle is float64,
the GL float32; the tolerances below say how far float32 alone can take them apart.
"""
from __future__ import annotations

import numpy as np
import pytest

from mgl_gi.oracle.lib.camera import make_view
from mgl_gi.oracle.lib.shapes import sdf_normal, sdf_value
from mgl_gi.oracle.lib.world import build_world
from mgl_gi.oracle.prepass import prepass
from mgl_gi.passes.prepass import Prepass

from gl_backends import on_both_backends
from oracle_support import render_gl, scene

W, H = 64, 36

# (case, scene, frame). Analytic shapes are intersected in closed form on both sides.
ANALYTIC = [
    ("01-cornell", "cornell", 0),
    ("02-shapes", "shapes", 0),          # sphere, rotated box, plane, quad, emissive ball, quad light
    ("03-motion-f0", "motion", 0),       # camera keys start at 0: no camera motion yet
    ("04-motion-f2", "motion", 2),       # camera half way between its keys, objects moving
    ("05-motion-f6", "motion", 6),       # camera held after its last key, objects still moving
]
SDF = [
    ("06-torus", "torus", 0),
    ("07-mandelbulb", "mandelbulb", 0),
]


def _both(gl_ctx, name, frame, scene_code=True):
    s = scene(name)
    _, gl = render_gl(gl_ctx, s, W, H, bounces=0, frame=frame,
                      pass_params={"prepass": Prepass.Params(scene_code=scene_code)})
    return s, gl, prepass(s, W, H, frame)


@on_both_backends
@pytest.mark.parametrize("case,name,frame", ANALYTIC + SDF, ids=[c[0] for c in ANALYTIC + SDF])
def test_object_ids_agree(gl_ctx, case, name, frame):
    """The same object is seen through (almost) every pixel centre.

    Tolerance: 99% of pixels. A pixel centre that falls exactly on an edge shared by two
    surfaces (the symmetric Cornell camera puts whole runs of them on the box's corner
    edges: 16 of 2304 pixels) goes to either surface on float rounding; those pixels must
    still agree on the position, which both surfaces share (checked to float32 precision)."""
    s, gl, ref = _both(gl_ctx, name, frame)
    same = gl["object_id"] == ref["object_id"]
    assert same.mean() >= 0.99, f"{case}: object ids agree on {same.mean():.4f} of the pixels"
    diff = ~same & (gl["object_id"] >= 0) & (ref["object_id"] >= 0)
    if diff.any():
        err = np.abs(gl["position"][diff, :3] - ref["position"][diff, :3]).max()
        assert err <= 1e-4, f"{case}: pixels with different ids are {err:.3g} m apart (not an edge tie)"


@on_both_backends
@pytest.mark.parametrize("scene_code", [True, False], ids=["scene_code", "generic"])
@pytest.mark.parametrize("case,name,frame", ANALYTIC, ids=[c[0] for c in ANALYTIC])
def test_gbuffer_matches_oracle(gl_ctx, case, name, frame, scene_code):
    """Every G-buffer channel agrees on pixels that see the same object.

    Tolerances (float32 on the GL side):
    - position and depth: 2e-5 max(1 m, depth). The float32 ray direction carries ~1e-7
      relative error; a plane hit at grazing incidence (t up to ~100 m near the horizon)
      multiplies it by 1 / cos (~50); measured up to 9e-6 depth.
    - normal 5e-4: sphere normals are (p - c) / r from that float32 hit point, with radii
      down to 0.15 m here; quad, plane and box normals agree to 1e-7 (measured 1.5e-4 max).
    - albedo and material 1e-6: the same numbers, stored as float32.
    - motion 2e-3 pixels: two float32 projections over a 64 px frame (measured 2e-5).
    Both the scene's generated intersection code (the default) and the generic loop are held
    to these: constant folding moves a result by a float32 ulp at most.
    """
    s, gl, ref = _both(gl_ctx, name, frame, scene_code)
    same = gl["object_id"] == ref["object_id"]
    scale = np.maximum(1.0, ref["depth"])
    tol = {"position": 2e-5 * scale, "depth": 2e-5 * scale, "normal": 5e-4, "albedo": 1e-6, "material": 1e-6,
           "motion": 2e-3}
    for k, t in tol.items():
        err = np.abs(gl[k] - ref[k])
        err = err.max(axis=-1) if err.ndim == 3 else err
        bad = same & (err > t)
        assert not bad.any(), f"{case}: {k} differs by up to {float(err[same].max()):.3g} on {bad.sum()} pixels"


@pytest.mark.parametrize("case,name,frame", SDF, ids=[c[0] for c in SDF])
def test_sdf_hits_lie_on_the_oracle_surface(gl_ctx, case, name, frame):
    """Sphere-traced hits: the GL's float32 hit points lie on the surface as the float64
    oracle sees it, with its normals, and both find about the same depth.

    eps = 0.25 scene_eps + 2e-4 t is the marcher's own hit threshold (lib/sdf.glsl):
    - |SDF(p_gl)| <= 2 eps at every GL hit: the GL stops when its float32 SDF is below
      eps; float32 error in the SDF (the Mandelbulb's 8 iterations amplify it) may add
      up to about another eps (measured max 1.4 eps).
    - depth within 2 eps on 97% of the pixels both hit: the two marches stop at most one
      step (<= eps near the surface) apart, except along grazing rays in the fractal's
      crevices, where float32 and float64 distance estimates part (measured: 99% within
      1.5 eps on the Mandelbulb, 100% within 0.01 eps on the torus).
    - the GL normal is the oracle's SDF gradient at the GL point: cos >= 0.9 on 97% of
      those pixels (finite differences at h ~ eps of a fractal are sensitive to the
      float32 rounding of the SDF; measured 99% above 0.95)."""
    s, gl, ref = _both(gl_ctx, name, frame)
    world = build_world(s, frame)
    cam = make_view(s.camera.at(frame), W, H).position
    for i, prim in enumerate(world.objects):
        if prim.kind not in ("torus", "mandelbulb"):
            continue
        mine = gl["object_id"] == i
        assert mine.sum() > 50, f"{case}: the GL prepass sees the {prim.kind} in only {mine.sum()} pixels"
        p = gl["position"][mine, :3].astype(np.float64)
        t = np.linalg.norm(p - cam, axis=1)
        eps = 0.25 * world.scene_eps + world.sdf_rel_eps * t
        d = np.abs(sdf_value(prim, p)) / eps
        assert d.max() <= 2.0, f"{case}: a GL hit point is {d.max():.2f} eps off the surface"
        both = mine & (ref["object_id"] == i)
        eps_b = 0.25 * world.scene_eps + world.sdf_rel_eps * ref["depth"][both]
        close = np.abs(gl["depth"][both] - ref["depth"][both]) <= 2.0 * eps_b
        assert close.mean() >= 0.97, f"{case}: depth within 2 eps on {close.mean():.4f} of the pixels"
        n = sdf_normal(prim, p, np.maximum(eps, 1e-5 * (prim.params.get("major") or prim.params["scale"])))
        rd = (p - cam) / t[:, None]
        n = np.where((np.einsum("ij,ij->i", rd, n) < 0.0)[:, None], n, -n)
        cos = np.einsum("ij,ij->i", n, gl["normal"][mine, :3])
        assert np.mean(cos >= 0.9) >= 0.97, f"{case}: normals agree (cos >= 0.9) on {np.mean(cos >= 0.9):.4f}"


def test_miss_conventions(gl_ctx):
    """Where nothing is hit: object_id -1, position, normal, depth, albedo, material all 0,
    motion 0 for a camera that does not move (the sky is at infinity). Exact on both sides."""
    s = scene("mandelbulb")                 # the fractal against the sky
    _, gl = render_gl(gl_ctx, s, W, H, bounces=0)
    ref = prepass(s, W, H)
    for g in (gl, ref):
        sky = g["object_id"] < 0
        assert sky.sum() > 100 and (~sky).sum() > 100
        assert np.all(g["object_id"][sky] == -1.0)
        for k in ("position", "normal", "albedo", "material"):
            assert np.all(g[k][sky] == 0.0), k
        assert np.all(g["depth"][sky] == 0.0)
        assert np.abs(g["motion"]).max() <= (1e-9 if g is ref else 1e-4)
        assert np.all(g["position"][~sky, 3] == 1.0) and np.all(np.abs(g["normal"][~sky, 3]) == 1.0)


def test_object_id_and_light_conventions(gl_ctx):
    """object_id indexes the scene's objects in file order, then the quad lights: the Cornell
    light (the only light, after 7 objects) is id 7 (-1: the open front shows the sky), black (albedo 0), with roughness 1, and
    shows its radiance in the emission buffer (seen from below, its front). Normals face the
    camera, with w = +1 on front faces: all the Cornell walls are seen from the front."""
    s = scene("cornell")
    r, gl = render_gl(gl_ctx, s, W, H, bounces=0)
    ids = set(np.unique(gl["object_id"]).astype(int))
    assert ids == {-1, 0, 1, 2, 3, 4, 5, 6, 7}, ids
    lamp = gl["object_id"] == 7
    assert np.all(gl["albedo"][lamp, :3] == 0.0) and np.all(gl["material"][lamp] == [1.0, 0.0, 0.0, 0.0])
    assert np.allclose(gl["emission"][lamp, :3], s.lights[0].radiance)
    hit = gl["object_id"] >= 0
    assert np.all(gl["normal"][hit, 3] == 1.0)
    to_cam = np.asarray(s.camera.position) - gl["position"][hit, :3]
    assert np.all(np.einsum("ij,ij->i", gl["normal"][hit, :3], to_cam) > 0.0)


def test_motion_vectors_of_a_static_scene_are_zero(gl_ctx):
    """Frame 0 of the motion scene with its objects' velocities zeroed: the camera is held
    before its first key, so every motion vector is 0 (up to the projection's rounding:
    1e-4 px in float32, 1e-9 px in float64)."""
    import dataclasses
    s = scene("motion")
    s = dataclasses.replace(s, objects=tuple(dataclasses.replace(o, velocity=(0.0, 0.0, 0.0)) for o in s.objects))
    _, gl = render_gl(gl_ctx, s, W, H, bounces=0, frame=0)
    assert np.abs(gl["motion"]).max() <= 1e-4
    assert np.abs(prepass(s, W, H, 0)["motion"]).max() <= 1e-9


def test_motion_vectors_point_back_to_the_previous_frame(gl_ctx):
    """Following a pixel's motion vector back lands on the same surface point in the previous
    frame's G-buffer: position_prev(x - motion) + velocity == position(x), for pixels of the
    moving sphere away from its silhouette (nearest-pixel lookup: tolerance half a pixel's
    footprint, 0.05 m at this distance)."""
    s = scene("motion")
    _, cur = render_gl(gl_ctx, s, W, H, bounces=0, frame=2)
    _, prev = render_gl(gl_ctx, s, W, H, bounces=0, frame=1)
    v = np.asarray(s.objects[1].velocity)
    ys, xs = np.nonzero(cur["object_id"] == 1)
    film = np.stack([xs + 0.5, ys + 0.5], axis=1) - cur["motion"][ys, xs]
    px = np.floor(film).astype(int)
    inside = (px[:, 0] >= 0) & (px[:, 0] < W) & (px[:, 1] >= 0) & (px[:, 1] < H)
    px, ys, xs = px[inside], ys[inside], xs[inside]
    same = prev["object_id"][px[:, 1], px[:, 0]] == 1
    assert same.mean() >= 0.9, f"only {same.mean():.3f} of the sphere's pixels map back onto it"
    moved = prev["position"][px[same, 1], px[same, 0], :3] + v
    err = np.linalg.norm(moved - cur["position"][ys[same], xs[same], :3], axis=1)
    assert np.median(err) <= 0.05, f"median distance {np.median(err):.3f} m"
