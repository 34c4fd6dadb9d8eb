"""Drawing a pool buffer into the viewer's window (glsl/blit.glsl, the tone maps of compose)."""
from __future__ import annotations

import numpy as np

from ..tonemap import tonemap
from .views import MODE_DEPTH, View


class Blitter:
    """Draws one buffer texture into the bound framebuffer, letterboxed to keep its aspect."""

    def __init__(self, ctx):
        import moderngl
        from ..gl.preprocess import preprocess
        self.ctx = ctx
        vs, fs = (preprocess("blit.glsl", {stage: 1})[0] for stage in ("VERTEX_STAGE", "FRAGMENT_STAGE"))
        self.program = ctx.program(vertex_shader=vs, fragment_shader=fs)
        self.vao = ctx.vertex_array(self.program, [])
        self._triangles = moderngl.TRIANGLES
        self._offscreen = {}

    def draw(self, texture, view: View, target_size, settings, depth_scale: float):
        w, h = target_size
        tw, th = texture.size
        s = min(w / tw, h / th)
        vw, vh = max(1, round(tw * s)), max(1, round(th * s))
        vx, vy = (w - vw) // 2, (h - vh) // 2
        self.ctx.viewport = (0, 0, w, h)
        self.ctx.clear(0.0, 0.0, 0.0, 1.0)
        self.ctx.viewport = (vx, vy, vw, vh)
        texture.use(location=0)
        p = self.program
        p["u_image"].value = 0
        p["u_mode"].value = view.mode
        p["u_tonemap"].value = tonemap(settings.tonemap).id if view.exposed else 0
        p["u_gain"].value = float(2.0 ** settings.exposure) if view.exposed else 1.0
        p["u_scale"].value = float(depth_scale if view.mode == MODE_DEPTH else view.scale)
        self.vao.render(mode=self._triangles, vertices=3)

    def capture(self, texture, view: View, settings, depth_scale: float) -> np.ndarray:
        """The view at the buffer's own size as H x W x 3 uint8 (row 0 at the top): a screenshot
        that does not depend on the window's size or its pixel density."""
        size = texture.size
        fbo = self._offscreen.get(size)
        if fbo is None:
            fbo = self.ctx.framebuffer(color_attachments=[self.ctx.texture(size, 4, dtype="f1")])
            self._offscreen[size] = fbo
        fbo.use()
        self.draw(texture, view, size, settings, depth_scale)
        rgb = np.frombuffer(fbo.read(components=3, alignment=1), dtype=np.uint8)
        return rgb.reshape(size[1], size[0], 3)[::-1].copy()

