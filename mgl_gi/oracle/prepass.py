"""Oracle of stage 1 (glsl/prepass.glsl): primary visibility into the G-buffer, in NumPy.

One ray through each pixel centre (x + 0.5, y + 0.5) of the frame's camera (plus the
frame jitter, when given: mgl_gi/jitter.py),
closest hit over all objects (oracle/lib/shapes.py). Buffers, as the GL pass
writes them (H x W x C, row 0 at the top; C as in mgl_gi.buffers):

- position (4): the hit point, w = 1; all 0 on the sky
- normal (4): the outward normal turned to face the camera, w = +1 when the front
  (outward) face was hit, -1 for the back; all 0 on the sky
- depth (H x W): view-space z = (p - camera) . forward; 0 on the sky
- albedo (4): rgb, w = 1; material (4): roughness, metallic, specular, glossy flag
  (roughness < glossy_threshold and a specular lobe); both 0 on the sky. Quad
  lights are black, roughness 1, metallic 0, specular 0.
- motion (2): film point (the pixel centre, or jittered) minus where the point was in the
  previous frame's image:
  the point moved back by its object's velocity (metres per frame), projected by
  the camera at frame - 1 (oracle/lib/camera.project); on the sky the direction
  itself is projected (a point at infinity). Behind the previous camera the
  projection is (-1e6, -1e6).
- object_id (H x W): index into the object list of oracle/lib/world.py (scene
  objects, then quad lights); -1 on the sky.
"""
from __future__ import annotations

import numpy as np

from ..scene import model as m
from .lib.camera import make_view, pixel_grid, project, ray_directions
from .lib.shapes import trace
from .lib.world import build_world


def prepass(scene: m.Scene, width: int, height: int, frame: int = 0, sdf_max_steps: int = 256,
            sdf_rel_eps: float = 2e-4, jitter: tuple[float, float] = (0.0, 0.0)) -> dict[str, np.ndarray]:
    """The G-buffer of `scene` at `frame`, float64, as a dict of arrays named like the buffers;
    `jitter` (pixels) moves every ray's film point off the pixel centre (the frame jitter)."""
    world = build_world(scene, frame, sdf_max_steps, sdf_rel_eps)
    view = make_view(scene.camera.at(frame), width, height)
    prev = make_view(scene.camera.at(frame - 1), width, height)
    px, py = pixel_grid(width, height)
    centre = np.stack([px + 0.5 + jitter[0], py + 0.5 + jitter[1]], axis=1).astype(np.float64)
    rd = ray_directions(view, centre)
    ro = np.tile(view.position, (len(rd), 1))
    t, obj, nrm = trace(world, ro, rd)
    hit = obj >= 0
    N = len(rd)
    position, normal = np.zeros((N, 4)), np.zeros((N, 4))
    albedo, material = np.zeros((N, 4)), np.zeros((N, 4))
    depth = np.zeros(N)
    motion = centre - project(prev, rd)            # the sky is at infinity
    i = np.nonzero(hit)[0]
    p = view.position + t[i, None] * rd[i]
    front = np.einsum("ij,ij->i", rd[i], nrm[i]) < 0.0
    position[i, :3], position[i, 3] = p, 1.0
    normal[i, :3] = np.where(front[:, None], nrm[i], -nrm[i])
    normal[i, 3] = np.where(front, 1.0, -1.0)
    depth[i] = (p - view.position) @ view.forward
    rows = world.object_material[obj[i]]
    sf = world.surfaces
    albedo[i, :3], albedo[i, 3] = sf.albedo[rows], 1.0
    material[i] = np.stack([sf.roughness[rows], sf.metallic[rows], sf.specular[rows],
                            world.glossy_flags[rows].astype(np.float64)], axis=1)
    velocity = np.array([o.velocity for o in world.objects]).reshape(-1, 3)
    previous = p - velocity[obj[i]]
    motion[i] = centre[i] - project(prev, previous - prev.position)
    shape = (height, width)
    return {"position": position.reshape(shape + (4,)), "normal": normal.reshape(shape + (4,)),
            "depth": depth.reshape(shape), "albedo": albedo.reshape(shape + (4,)),
            "material": material.reshape(shape + (4,)), "motion": motion.reshape(shape + (2,)),
            "object_id": np.where(hit, obj, -1).astype(np.float64).reshape(shape)}
