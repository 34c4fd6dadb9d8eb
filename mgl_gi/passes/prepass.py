"""Stage 1: primary visibility into the G-buffer (glsl/prepass.glsl; oracle: oracle/prepass.py).

Triangle meshes are either rasterized (`mesh_primary = "raster"`, the paper's hybrid:
glsl/prepass_raster.glsl draws a visibility buffer, prepass.glsl resolves it and merges it
by depth with the ray-traced shapes) or traced through their BVH like every other shape
(`"ray"`). The default, `"auto"`, keeps whichever is faster: the rasterizer's cost grows
with the triangle count and the BVH's with the pixel count (barely with triangles), so
"auto" rasterizes up to `raster_max_triangles_per_pixel` triangles per pixel, where
tools/bench_bvh.py found the two crossing on llvmpipe (it prints the ratios per size and
triangle count; rerun it to move the default on another machine).

The other shapes' primary rays go through the scene's generated `trace_objects`
(`scene_code`, mgl_gi/scene/codegen.py: each object's test as straight code with its
parameters as constants) instead of the generic loop with a shape switch: the same tests,
the same order; constant folding rounds the folded parts (a quad's normal, a box's
rotation) exactly where the generic shader rounds them at run time, so the G-buffer may
differ from the generic one by a float32 ulp (tests/test_prepass.py checks both against
the oracle). tools/bench_frame.py --variants times both.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..buffers import BufferSpec, ViewSpec
from ..errors import ShaderError
from ..gl.preprocess import preprocess
from ..graph import Reflection
from .base import FrameContext, RenderPass, SdfParams
from .params import at_least, boolean, one_of, param

# The G-buffer (DESIGN.md's AOV names): what is stored (glsl/lib/gbuffer.glsl says how; the
# pool's read() unpacks it) and what its readers compute from it (ViewSpec: no storage).
GBUFFER = (
    BufferSpec("normal", "rgba32f", "world normal facing the camera; w = +1 front face, -1 back (stored: "
               "w = the view depth signed by the face)", packing="normal_depth"),
    BufferSpec("motion", "rg32f", "pixels, current minus previous position"),
    BufferSpec("object_id", "r32f", "object index; -1 on the sky"),
)
GEO_NORMAL = BufferSpec("geo_normal", "rgba16f", "geometric normal facing the camera (ray offsets); differs "
                        "from `normal` on smooth-shaded meshes; scenes with meshes only")
MATERIAL_ID = BufferSpec("material_id", "r32f", "index of the hit's material (a mesh part's, or the object's); "
                         "-1 on the sky; scenes with meshes only")
ALBEDO = BufferSpec("albedo", "rgba32f", "base colour with its texture; scenes with textures only")


def gbuffer_views(features) -> tuple[ViewSpec, ...]:
    """What the G-buffer's readers compute instead of reading it (lib/gbuffer.glsl): the
    depth from the normal's w (where it is stored, signed by the face), the position from the depth; the material (and the albedo, unless textures vary it inside a
    material) from the scene's tables at the hit's material, which is the object's unless
    meshes have parts (material_id)."""
    material = ("material_id",) if features.has_mesh else ("object_id",)
    views = [ViewSpec("depth", ("normal",), 1, "view-space z, positive in front; 0 on the sky (the normal's w, unsigned)"),
             ViewSpec("position", ("normal",), 4, "world position (w = 1 on a hit, 0 on the sky), from depth "
                      "and the camera ray"),
             ViewSpec("material", material, 4, "roughness, metallic, specular, glossy flag, from the hit's material")]
    if not features.num_textures:
        views.append(ViewSpec("albedo", material, 4, "base colour, from the hit's material"))
    return tuple(views)

MESH_PRIMARY = ("auto", "raster", "ray")


class Prepass(RenderPass):
    name = "prepass"
    more_glsl = ("prepass_raster.glsl",)           # MeshRasterizer's vertex and fragment shaders
    # With scene_code, the scene's tables as constants too: each pixel's object velocity for its
    # motion vector (lib/scene.glsl object_velocity; a buffer read at the pixel's object is a
    # gather per lane on llvmpipe: this pass 0.57x its time at 1280x720 on paper_room without it)
    scene_tables = True

    @dataclass(frozen=True)
    class Params(SdfParams):
        # how primary rays find meshes: "raster", "ray" (BVH) or "auto"
        mesh_primary: str = param("auto", one_of(*MESH_PRIMARY))
        # "auto" rasterizes up to this many triangles per pixel (llvmpipe's crossover, module doc)
        raster_max_triangles_per_pixel: float = param(0.7, at_least(0.0))
        # primary rays through the scene's generated code (mgl_gi/scene/codegen.py) rather than
        # the generic loop over the object buffer (the same tests; see the module doc)
        scene_code: bool = param(True, boolean)

    def __init__(self, params=None):
        super().__init__(params)
        self.scene_code = self.params.scene_code
        self._raster = None
        self._rasterize = self.params.mesh_primary == "raster"

    def rasterizes(self, fc: FrameContext) -> bool:
        """Whether this frame's meshes are rasterized (else traced through their BVH)."""
        if not fc.features.has_mesh or self.params.mesh_primary == "ray":
            return False
        if self.params.mesh_primary == "raster":
            return True
        pixels = fc.settings.width * fc.settings.height
        return fc.scene_uniforms.get("u_num_triangles", 0) <= self.params.raster_max_triangles_per_pixel * pixels

    def defines(self, features, settings) -> dict:
        return {"MESH_RASTER": 1} if features.has_mesh and self._rasterize else {}

    def reflect(self, features, settings) -> Reflection:
        stored = GBUFFER + ((GEO_NORMAL, MATERIAL_ID) if features.has_mesh else ()) \
            + ((ALBEDO,) if features.num_textures else ())
        return Reflection(self.name).write(*stored).view(*gbuffer_views(features))

    def run(self, fc: FrameContext) -> None:
        self._rasterize = self.rasterizes(fc)          # before the program is chosen (defines)
        call = self.call(fc)
        if self._rasterize:
            if self._raster is None or self._raster.ctx is not fc.ctx:
                self._raster = MeshRasterizer(fc.ctx, fc.defines)
            call.read_texture("u_visibility", self._raster.draw(fc))
        call.write(*self.reflection(fc).writes).uniforms(**self.params.uniforms()).dispatch()

    def release(self) -> None:
        if self._raster is not None:
            self._raster.release()
            self._raster = None


class MeshRasterizer:
    """Draws all mesh triangles into a visibility buffer (R32I: 1 + triangle id, 0 = none)."""

    def __init__(self, ctx, defines: dict):
        import moderngl
        self.ctx = ctx
        sources = {}
        for stage in ("VERTEX_STAGE", "FRAGMENT_STAGE"):
            d = dict(defines)
            d[stage] = 1
            sources[stage] = preprocess(Prepass.more_glsl[0], d)
        try:
            self.program = ctx.program(vertex_shader=sources["VERTEX_STAGE"][0],
                                       fragment_shader=sources["FRAGMENT_STAGE"][0])
        except moderngl.Error as e:
            raise ShaderError("prepass_raster.glsl: GLSL compile/link failed:\n"
                              + sources["VERTEX_STAGE"][1].explain(str(e))) from None
        self.vao = ctx.vertex_array(self.program, [])
        self._targets = {}

    def _target(self, width: int, height: int):
        if (width, height) not in self._targets:
            vis = self.ctx.texture((width, height), 1, dtype="i4")
            vis.filter = (self.ctx.NEAREST, self.ctx.NEAREST)   # an integer texture must not filter
            depth = self.ctx.depth_renderbuffer((width, height))
            self._targets[(width, height)] = (vis, self.ctx.framebuffer([vis], depth))
        return self._targets[(width, height)]

    def release(self) -> None:
        """Frees the program, the vertex array and the visibility targets."""
        for vis, fbo in self._targets.values():
            fbo.release()
            vis.release()
        self._targets.clear()
        self.vao.release()
        self.program.release()

    def draw(self, fc: FrameContext):
        """Rasterizes this frame's meshes; returns the visibility texture."""
        import moderngl
        s = fc.settings
        vis, fbo = self._target(s.width, s.height)
        fbo.use()
        self.ctx.viewport = (0, 0, s.width, s.height)
        fbo.clear(depth=1.0)
        vis.write(np.zeros((s.height, s.width), np.int32).tobytes())
        u = fc.scene_uniforms
        view_proj = view_projection(fc.camera_uniforms, s.width / s.height,
                                    u["u_mesh_bounds_min"], u["u_mesh_bounds_max"], (s.width, s.height))
        if view_proj is None:                     # every mesh behind the camera
            return vis
        for binding, buf in fc.scene_buffers.items():
            buf.bind_to_storage_buffer(binding)
        for name, value in (("u_view_proj", view_proj), ("u_cam_pos", fc.camera_uniforms["u_cam_pos"])):
            if name in self.program:
                self.program[name].write(np.ascontiguousarray(value, np.float32).tobytes())
        self.ctx.enable(moderngl.DEPTH_TEST)
        self.ctx.disable(moderngl.CULL_FACE)     # meshes are two-sided, as for the rays
        try:
            self.vao.render(moderngl.TRIANGLES, vertices=3 * int(u["u_num_triangles"]))
        finally:
            self.ctx.disable(moderngl.DEPTH_TEST)
        return vis


def view_projection(cam: dict, aspect: float, lo, hi, size: tuple[int, int] | None = None):
    """The matrix from camera-relative positions to clip space for the rays of lib/camera.glsl
    through the pixels' film points (their centres shifted by the frame's `u_jitter` in `cam`,
    when `size` (width, height) is given), or None when the meshes' bounds lie behind the camera.

    Near and far planes enclose the meshes' bounds: far just past the farthest corner, near
    at the nearest one, but no nearer than 1e-4 of far (24-bit depth keeps ~1e-3 relative
    resolution there). Geometry nearer than that to the camera is clipped.
    """
    f = np.asarray(cam["u_cam_forward"], np.float64)
    r = np.asarray(cam["u_cam_right"], np.float64)
    up = np.asarray(cam["u_cam_up"], np.float64)
    t = float(cam["u_tan_half_fov"])
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    z = (corners - np.asarray(cam["u_cam_pos"])) @ f
    far = float(z.max()) * 1.001
    if not far > 0:
        return None
    near = max(float(z.min()) * 0.999, 1e-4 * far)
    if not math.isfinite(near) or near >= far:
        near = 1e-4 * far
    a, b = (far + near) / (far - near), -2.0 * far * near / (far - near)
    m = np.zeros((4, 4))
    m[0, :3] = r / (t * aspect)
    m[1, :3] = -up / t                # image row 0 (the top) at texture row 0: flip y
    m[2, :3], m[2, 3] = a * f, b
    m[3, :3] = f
    if size is not None:              # the pixel whose film point a ray goes through rasterizes it
        jx, jy = cam.get("u_jitter", (0.0, 0.0))
        m[0, :3] -= 2.0 * jx / size[0] * f
        m[1, :3] -= 2.0 * jy / size[1] * f
    return m.T                        # GLSL mat4 uniforms are column-major
