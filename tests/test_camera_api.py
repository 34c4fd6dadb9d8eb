"""The public camera: mgl_gi.Camera, Camera.from_matrix, Renderer.render(frame, camera=...) with
the previous call's camera feeding motion vectors and reprojection, and Renderer.reset()."""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

import mgl_gi
from mgl_gi.camera import camera_to_world, world_to_camera
from mgl_gi.errors import MglGiError
from mgl_gi.resources import builtin_scene
from mgl_gi.scene.model import CameraKey

# A short camera path inside the Cornell box's x/y bounds, at the file camera's z, so that the
# scene's extent (and with it the ray offset epsilon) is the same with and without the keys.
PATH = [((-0.3, 1.0, 3.9), (0.0, 1.0, 0.0)), ((-0.1, 1.05, 3.9), (0.05, 1.0, 0.0)),
        ((0.1, 1.1, 3.9), (0.1, 0.95, 0.0)), ((0.3, 1.0, 3.9), (0.1, 0.9, 0.0))]


def _cornell(w=48, h=36):
    return mgl_gi.load_scene(builtin_scene("cornell")).with_render(width=w, height=h)


def test_camera_checks_its_arguments():
    """Each bad argument is one MglGiError line naming it."""
    cases = [(dict(position=(0, 0, 0), look_at=(0, 0, 0)), "Camera.look_at"),
             (dict(position=(0, 0, 0), look_at=(0, 0, -1), fov_y=180.0), "Camera.fov_y"),
             (dict(position=(0, 0, 0), look_at=(0, 0, -1), fov_y=0), "Camera.fov_y"),
             (dict(position=(0, 0, np.nan), look_at=(0, 0, -1)), "Camera.position"),
             (dict(position=(0, 0), look_at=(0, 0, -1)), "Camera.position"),
             (dict(position=(0, 0, 0), look_at=(0, 1, 0)), "Camera.up"),          # up parallel to the view
             (dict(position=(0, 0, 0), look_at=(0, 0, -1), up=(0, 0, 0)), "Camera.up")]
    for kw, where in cases:
        with pytest.raises(MglGiError, match=where) as e:
            mgl_gi.Camera(**kw)
        assert "\n" not in str(e.value)
    cam = mgl_gi.Camera(np.array([1, 2, 3]), [1, 2, 2])
    assert cam.position == (1.0, 2.0, 3.0) and cam.up == (0.0, 1.0, 0.0) and cam.fov_y == 45.0


def test_from_matrix_is_the_opengl_pose():
    """The identity pose looks along -Z with +Y up (OpenGL, pyrender, trimesh); a pose made by
    camera_to_world gives back the same camera (to 1e-12: float64 round trip); a uniform scale
    in the pose is ignored; shear, mirrors and projective rows are refused."""
    c = mgl_gi.Camera.from_matrix(np.eye(4), fov_y=30.0)
    assert c.position == (0.0, 0.0, 0.0) and c.fov_y == 30.0
    np.testing.assert_allclose(c.look_at, (0.0, 0.0, -1.0), atol=1e-15)
    np.testing.assert_allclose(c.up, (0.0, 1.0, 0.0), atol=1e-15)
    cam = mgl_gi.Camera((0.4, 1.2, 3.0), (-0.2, 0.8, 0.1), up=(0.1, 1.0, 0.0), fov_y=50.0)
    pose = cam.matrix()
    assert np.allclose(pose[:3, :3].T @ pose[:3, :3], np.eye(3), atol=1e-12)
    back = mgl_gi.Camera.from_matrix(pose, fov_y=50.0)
    np.testing.assert_allclose(camera_to_world(back), pose, atol=1e-12)
    np.testing.assert_allclose(mgl_gi.Camera.from_matrix(pose @ np.diag([2, 2, 2, 1.0]), 50.0).matrix(), pose,
                               atol=1e-12)
    # world_to_camera puts the look_at point on the -Z axis, in front of the camera
    p = world_to_camera(cam) @ np.array([*cam.look_at, 1.0])
    np.testing.assert_allclose(p[:2], 0.0, atol=1e-12)
    assert p[2] < 0
    for bad in (np.diag([1.0, 1.0, -1.0, 1.0]), np.array([[1, 0.5, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]]),
                np.array([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 1, 1.0]]), np.eye(3)):
        with pytest.raises(MglGiError, match="Camera.from_matrix"):
            mgl_gi.Camera.from_matrix(bad)


@pytest.mark.parametrize("denoise", ["rnlm", "svgf"])
def test_a_lean_renderer_takes_a_camera_from_code(gl_ctx, denoise):
    """Renderer(aovs=()) keeps only the beauty (its optional outputs dropped from the frame
    graph); a camera given from code switches it to the moving-camera graph, which must be
    built with the same kept buffers, and renders the same colour as a full renderer does."""
    base = _cornell()
    still = replace(base, camera=replace(base.camera, position=PATH[0][0], look_at=PATH[0][1]))
    lean = mgl_gi.Renderer(still, ctx=gl_ctx, denoise=denoise, aovs=())
    full = mgl_gi.Renderer(still, ctx=gl_ctx, denoise=denoise)
    for f, (pos, at) in enumerate(PATH[:2]):
        cam = mgl_gi.Camera(pos, at, fov_y=base.camera.fov_y)
        assert np.array_equal(lean.render(f, camera=cam, aovs=())["color"], full.render(f, camera=cam)["color"]), f
    lean.release()
    full.release()


@pytest.mark.parametrize("denoise", ["rnlm", "svgf"])
def test_a_camera_in_code_renders_as_the_same_camera_path_in_a_file(gl_ctx, denoise):
    """Four frames along a camera path given as [[camera.keys]] (one key per frame) and the same
    cameras given from code to a renderer of the scene without keys (a still camera in the file):
    colour and motion vectors equal bit for bit. The previous call's camera must feed the motion
    vectors and the reprojection for this to hold (frames 1-3 move); the still file must switch
    the filter to its moving-camera variant."""
    base = _cornell()
    keys = tuple(CameraKey(f, pos, at) for f, (pos, at) in enumerate(PATH))
    keyed = replace(base, camera=replace(base.camera, keys=keys))
    still = replace(base, camera=replace(base.camera, position=PATH[0][0], look_at=PATH[0][1]))
    a = mgl_gi.Renderer(keyed, ctx=gl_ctx, denoise=denoise)
    b = mgl_gi.Renderer(still, ctx=gl_ctx, denoise=denoise)
    for f, (pos, at) in enumerate(PATH):
        oa = a.render(f)
        ob = b.render(f, camera=mgl_gi.Camera(pos, at, fov_y=base.camera.fov_y))
        assert np.array_equal(oa["motion"], ob["motion"]), f
        assert np.array_equal(oa["color"], ob["color"]), f
    assert np.abs(oa["motion"]).max() > 0.5            # the camera did move on screen
    a.release()
    b.release()


def test_previous_call_camera_gives_the_motion_vectors(gl_ctx):
    """The first frame has no camera motion (zero motion vectors in a still scene); the next
    call's motion vectors are those of the camera step between the two calls: a sideways step of
    dx metres at depth z moves a point by dx / (z tan(fov/2) aspect) * width / 2 pixels."""
    scene = _cornell(64, 48)
    r = mgl_gi.Renderer(scene, ctx=gl_ctx, denoise="none")
    fov = 40.0
    first = r.render(0, camera=mgl_gi.Camera((0.0, 1.0, 3.9), (0.0, 1.0, 0.0), fov_y=fov))
    assert np.abs(first["motion"]).max() < 1e-4      # float32 reprojection of the same camera: ~1e-6 px
    dx = 0.05
    out = r.render(1, camera=mgl_gi.Camera((dx, 1.0, 3.9), (dx, 1.0, 0.0), fov_y=fov))
    hit = out["depth"] > 0
    expected = -dx / (out["depth"][hit] * np.tan(np.radians(fov / 2)) * (64 / 48)) * 64 / 2
    # to 1e-3 pixels: float32 positions and projections of coordinates of size ~4
    np.testing.assert_allclose(out["motion"][hit][:, 0], expected, atol=1e-3)
    np.testing.assert_allclose(out["motion"][hit][:, 1], 0.0, atol=1e-3)
    assert r.camera.position == (dx, 1.0, 3.9) and r.frame == 1
    r.release()


def test_frames_follow_on_and_reset_forgets_the_history(gl_ctx):
    """render() with no frame renders the frame after the previous one (0 first); reset() forgets
    the history: the frame after it equals the same frame from a fresh renderer, bit for bit,
    while rendering on without reset gives another (filtered) image."""
    scene = _cornell()
    keys = tuple(CameraKey(f, pos, at) for f, (pos, at) in enumerate(PATH))
    scene = replace(scene, camera=replace(scene.camera, keys=keys))
    r = mgl_gi.Renderer(scene, ctx=gl_ctx)
    for _ in range(3):
        r.render(aovs=())
    assert [s.frame for s in r.stats] == [0, 1, 2]
    continued = r.render(aovs=())["color"]          # frame 3 with history
    r.reset()
    assert r.frame is None and r.camera is None
    r.render(2, aovs=())
    fresh = mgl_gi.Renderer(scene, ctx=gl_ctx)
    fresh.render(2, aovs=())
    again, ref = r.render(3, aovs=())["color"], fresh.render(3, aovs=())["color"]
    assert np.array_equal(again, ref)
    assert not np.array_equal(again, continued)     # the history of frames 0-2 made a difference
    r.release()
    fresh.release()


def test_render_refuses_a_camera_of_another_type(gl_ctx):
    r = mgl_gi.Renderer(_cornell(16, 16), ctx=gl_ctx)
    with pytest.raises(MglGiError, match="camera: expected an mgl_gi.Camera"):
        r.render(0, camera=np.eye(4))
    r.release()
