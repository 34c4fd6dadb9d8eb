"""Traces arbitrary rays through a packed scene on the GPU (glsl/raycast.glsl), for tests and tools.

    rc = RayCaster(ctx, scene)
    hits = rc.trace(origins, directions)     # dict: t (inf on a miss), object, normal, shading_normal

Not a pipeline stage: it runs the same lib/intersect.glsl queries as the passes, with the
scene's own #defines, on rays given as arrays instead of through the camera.
"""
from __future__ import annotations

import numpy as np

from ..scene import model as m
from ..scene.features import scene_features
from ..scene.gpu import pack_scene
from .dispatch import ShaderCache

WIDTH = 256


class RayCaster:
    """The scene's SSBOs, uploaded once, and the raycast kernel compiled for its features."""

    def __init__(self, ctx, scene: m.Scene, frame: float = 0.0):
        self.ctx = ctx
        self.features = scene_features(scene)
        self.shaders = ShaderCache(ctx)
        packed = pack_scene(scene, frame)
        self.buffers = {b: ctx.buffer(a.tobytes()) for b, a in packed.storage().items()}
        self.uniforms = {"u_num_objects": packed.num_objects, "u_num_lights": packed.num_lights,
                         "u_scene_eps": float(packed.scene_eps), **packed.mesh_uniforms()}
        self._textures: dict = {}

    def _texture(self, name, height):
        key = (name, height)
        if key not in self._textures:
            tex = self.ctx.texture((WIDTH, height), 4, dtype="f4")
            tex.filter = (self.ctx.NEAREST, self.ctx.NEAREST)
            self._textures[key] = tex
        return self._textures[key]

    def trace(self, origins, directions, tmax=np.inf, any_hit=False, repeat: int = 1) -> dict:
        """Closest (or any) hits of rays (N x 3 each; directions are normalized, so t is a distance).
        `repeat` runs the kernel that many times (for timing); the result is the same."""
        o = np.asarray(origins, np.float32).reshape(-1, 3)
        d = np.asarray(directions, np.float64).reshape(-1, 3)
        d = (d / np.linalg.norm(d, axis=1, keepdims=True)).astype(np.float32)
        n = len(o)
        height = max(1, -(-n // WIDTH))
        tm = np.broadcast_to(np.asarray(tmax, np.float32), (n,))
        tm = np.where(np.isfinite(tm), tm, 1e30).astype(np.float32)
        rows = np.zeros((2, height * WIDTH, 4), np.float32)
        rows[0, :n, :3], rows[0, :n, 3], rows[1, :n, :3] = o, tm, d
        t_org, t_dir = self._texture("origin", height), self._texture("dir", height)
        t_org.write(rows[0].tobytes())
        t_dir.write(rows[1].tobytes())
        outs = [self._texture(k, height) for k in ("hit", "normal", "shading")]
        prog = self.shaders.get("raycast.glsl", self.features.defines())
        for _ in range(repeat):
            call = prog.call()
            for binding, buf in self.buffers.items():
                call.storage(binding, buf)
            call.read_as("u_ray_origin", t_org).read_as("u_ray_dir", t_dir)
            for name, tex in zip(("img_hit", "img_hit_normal", "img_hit_shading"), outs):
                call.write_as(name, tex)
            call.uniforms(**self.uniforms, u_num_rays=n, u_any_hit=int(any_hit)).dispatch(WIDTH, height)
        self.ctx.finish()
        hit, normal, shading = (np.frombuffer(t.read(), np.float32).reshape(-1, 4)[:n] for t in outs)
        t = np.where(hit[:, 1] >= 0, hit[:, 0], np.inf)
        return {"t": t, "object": hit[:, 1].astype(np.int64), "normal": normal[:, :3].copy(),
                "shading_normal": shading[:, :3].copy()}

    def release(self):
        for b in self.buffers.values():
            b.release()
        for t in self._textures.values():
            t.release()
