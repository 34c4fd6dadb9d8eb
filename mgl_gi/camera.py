"""A pinhole camera placed from code, and the matrices of any camera state.

    cam = mgl_gi.Camera(position=(0, 1, 3), look_at=(0, 1, 0))           # fov_y 45 degrees
    cam = mgl_gi.Camera.from_matrix(pose, fov_y=40.0)                       # a 4x4 camera-to-world pose
    out = renderer.render(frame, camera=cam)

Conventions (OpenGL's, as trimesh and pyrender use them): camera space is right-handed,
+X right, +Y up, and the camera looks along **-Z**. A camera-to-world matrix (a "pose") has
the camera's right, up and backward (-forward) unit vectors as its first three columns and
its position as the fourth; it maps column vectors, p_world = M @ [p_cam, 1]. World space is
the scene format's: metres, right-handed, +Y up. `fov_y` is the vertical field of view in
degrees; the horizontal one follows from the image's aspect ratio (square pixels).

The image: pixel row 0 is the top, pixel centres at +0.5 (DESIGN.md). `ndc_matrix` gives
OpenEXR's `worldToNDC` convention (x right, y down, (0, 0) the top-left corner of the image
and (1, 1) the bottom-right one); `exr_world_to_camera` OpenEXR's `worldToCamera` (camera
space left-handed, +Z forward), both for the row vectors OpenEXR multiplies.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .errors import MglGiError
from .scene.model import CameraState, Vec3

__all__ = ["Camera", "camera_to_world", "world_to_camera", "projection_matrix", "ndc_matrix",
           "exr_world_to_camera", "exr_world_to_ndc"]


def _vec3(name: str, v) -> Vec3:
    try:
        a = np.asarray(v, dtype=np.float64)
    except (TypeError, ValueError):
        raise MglGiError(f"Camera.{name}: expected 3 finite numbers, found {v!r}") from None
    if a.shape != (3,) or not np.all(np.isfinite(a)) or np.any(np.abs(a) > 3.4e38):
        raise MglGiError(f"Camera.{name}: expected 3 finite numbers (|x| <= 3.4e38, the GPU's float32), found {v!r}")
    return (float(a[0]), float(a[1]), float(a[2]))


@dataclass(frozen=True)
class Camera(CameraState):
    """A pinhole camera at `position` looking at `look_at`, `up` the image's up direction,
    `fov_y` the vertical field of view in degrees (0 < fov_y < 180).

    Give it to `Renderer.render(frame, camera=cam)`; the renderer remembers the previous
    call's camera for motion vectors and reprojection. It is a `CameraState` (what a scene
    file's camera path gives at one frame), so both work wherever one is expected.
    Bad values raise MglGiError, one line naming the argument.
    """
    up: Vec3 = (0.0, 1.0, 0.0)
    fov_y: float = 45.0

    def __post_init__(self):
        position, look_at, up = _vec3("position", self.position), _vec3("look_at", self.look_at), _vec3("up", self.up)
        fov = self.fov_y
        if isinstance(fov, bool) or not isinstance(fov, (int, float, np.floating, np.integer)) \
                or not math.isfinite(fov) or not 0.0 < fov < 180.0:
            raise MglGiError(f"Camera.fov_y: expected degrees in (0, 180), found {fov!r}")
        view = np.subtract(look_at, position)
        length = float(np.linalg.norm(view))
        if not length > 1e-12 * max(1.0, float(np.max(np.abs(position)))):
            raise MglGiError(f"Camera.look_at: expected a point other than position {list(position)}, found {list(look_at)}")
        up_len = float(np.linalg.norm(up))
        if up_len == 0.0:
            raise MglGiError("Camera.up: expected a non-zero vector, found [0.0, 0.0, 0.0]")
        if abs(float(np.dot(view / length, np.asarray(up) / up_len))) > 0.999999:
            raise MglGiError(f"Camera.up: expected a direction not parallel to the view direction "
                             f"(look_at - position), found {list(up)}")
        for name, value in (("position", position), ("look_at", look_at), ("up", up), ("fov_y", float(fov))):
            object.__setattr__(self, name, value)

    @classmethod
    def from_matrix(cls, cam_to_world, fov_y: float = 45.0) -> "Camera":
        """The camera of a 4x4 (or 3x4) camera-to-world matrix in OpenGL's convention: columns
        right, up, backward (the camera looks along -Z), position; column vectors
        (p_world = M @ p_cam), as pyrender's and trimesh's camera poses. The rotation part
        may carry a uniform scale; a matrix that is not a rotation (shear, a mirror, a
        projective last row) raises MglGiError."""
        try:
            mat = np.asarray(cam_to_world, dtype=np.float64)
        except (TypeError, ValueError):
            raise MglGiError(f"Camera.from_matrix: expected a 4x4 matrix, found {type(cam_to_world).__name__}") from None
        if mat.shape not in ((4, 4), (3, 4)) or not np.all(np.isfinite(mat)):
            raise MglGiError(f"Camera.from_matrix: expected a finite 4x4 (or 3x4) matrix, found shape {mat.shape}")
        if mat.shape == (4, 4) and not np.allclose(mat[3], (0.0, 0.0, 0.0, 1.0), atol=1e-9 * max(1.0, abs(mat[3, 3]))):
            raise MglGiError(f"Camera.from_matrix: expected the last row 0, 0, 0, 1 (an affine pose), "
                             f"found {mat[3].tolist()}")
        rot = mat[:3, :3]
        scales = np.linalg.norm(rot, axis=0)
        if not np.all(scales > 0):
            raise MglGiError("Camera.from_matrix: a column of the rotation part is zero")
        unit = rot / scales
        if not (np.allclose(unit.T @ unit, np.eye(3), atol=1e-4) and np.linalg.det(unit) > 0
                and np.allclose(scales, scales.mean(), rtol=1e-4)):
            raise MglGiError("Camera.from_matrix: the rotation part is not a rotation (orthogonal columns, "
                             "uniform scale, determinant > 0): not a camera pose")
        position = mat[:3, 3]
        forward = -unit[:, 2]
        return cls(tuple(position), tuple(position + forward), tuple(unit[:, 1]), fov_y)

    @classmethod
    def from_state(cls, state: CameraState) -> "Camera":
        """The same camera as a scene file's camera state (scene.camera.at(frame))."""
        return cls(state.position, state.look_at, state.up, state.fov_y)

    def matrix(self) -> np.ndarray:
        """The 4x4 camera-to-world matrix (OpenGL convention); `Camera.from_matrix` inverts it."""
        return camera_to_world(self)


def _basis(state: CameraState):
    from .scene.gpu import camera_basis          # the basis the shaders get
    return camera_basis(state)


def camera_to_world(state: CameraState) -> np.ndarray:
    """4x4 camera-to-world (columns right, up, backward, position; the camera looks along -Z)."""
    forward, right, up, _ = _basis(state)
    m = np.eye(4)
    m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3] = right, up, -forward, state.position
    return m


def world_to_camera(state: CameraState) -> np.ndarray:
    """4x4 world-to-camera in OpenGL's camera space (right-handed, -Z forward), column vectors."""
    c2w = camera_to_world(state)
    m = np.eye(4)
    m[:3, :3] = c2w[:3, :3].T
    m[:3, 3] = -c2w[:3, :3].T @ c2w[:3, 3]
    return m


def projection_matrix(state: CameraState, aspect: float, near: float = 0.01, far: float = 1000.0) -> np.ndarray:
    """OpenGL's perspective projection (camera space to clip space, column vectors) for this
    camera's vertical field of view and `aspect` = width / height; NDC y points up, as in GL."""
    t = math.tan(math.radians(state.fov_y) / 2.0)
    m = np.zeros((4, 4))
    m[0, 0], m[1, 1] = 1.0 / (t * aspect), 1.0 / t
    m[2, 2], m[2, 3] = -(far + near) / (far - near), -2.0 * far * near / (far - near)
    m[3, 2] = -1.0
    return m


def ndc_matrix(state: CameraState, aspect: float) -> np.ndarray:
    """4x4 world to OpenEXR's NDC (column vectors): for a world point p, [x, y, z, w] =
    M @ [p, 1] and (x / w, y / w) is its place in the image, x right and y down, (0, 0) the
    top-left corner and (1, 1) the bottom-right corner of the image (pixel (i, j)'s centre at
    ((i + 0.5) / width, (j + 0.5) / height)); w is the depth (view-space z, as the `depth`
    buffer) and z / w = 1 / depth (an invertible matrix)."""
    t = math.tan(math.radians(state.fov_y) / 2.0)
    # camera space with +Z forward: x right, y up, z = depth
    flip = np.diag([1.0, 1.0, -1.0, 1.0])
    p = np.array([[0.5 / (t * aspect), 0.0, 0.5, 0.0],
                  [0.0, -0.5 / t, 0.5, 0.0],
                  [0.0, 0.0, 0.0, 1.0],
                  [0.0, 0.0, 1.0, 0.0]])
    return p @ flip @ world_to_camera(state)


def exr_world_to_camera(state: CameraState) -> np.ndarray:
    """OpenEXR's `worldToCamera` attribute: camera space left-handed (+X right, +Y up, +Z the
    viewing direction, as RenderMan's), stored for row vectors (p_cam = p_world @ M), float32."""
    flip = np.diag([1.0, 1.0, -1.0, 1.0])
    return (flip @ world_to_camera(state)).T.astype(np.float32)


def exr_world_to_ndc(state: CameraState, aspect: float) -> np.ndarray:
    """OpenEXR's `worldToNDC` attribute (see ndc_matrix), stored for row vectors, float32."""
    return ndc_matrix(state, aspect).T.astype(np.float32)
