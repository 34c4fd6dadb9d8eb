"""The frame graph: the only module that knows the order of the passes.

    prepass -> pathtrace -> [(ssdo) -> rnlm_temporal -> (rnlm_young) -> (ssao) -> rnlm_spatial+compose] -> resolve   denoise="rnlm"
    prepass -> pathtrace -> [svgf_temporal -> svgf_variance -> svgf_atrous] -> compose  -> resolve   denoise="svgf"
    prepass -> pathtrace -> [oidn (CPU)]                                     -> compose               denoise="oidn"
    prepass -> pathtrace                                                     -> compose               denoise="none"

The reconstruction (denoise="rnlm"): the temporal RNLM (eq. 2) fuses the raw 1 spp input
with its own previous output and is the only recursive state; the spatial RNLM filters
that for display, fading as the history grows; on the frames whose history is short
everywhere (the first, a reset, a camera cut) the young-history filter (rnlm_young) runs
between them, a-trous levels that rnlm_spatial reads in the history's place. Why temporal before spatial: a display
filter's bias then never enters the recursion, so a static view keeps converging
(tools/eval_paper_claim.py measures both claims). SSAO and SSDO (options, off by default:
measured, they do not lower the error for their cost; passes/ssao.py) enter as
confidence-weighted guides of the spatial filter. SSDO needs the G-buffer and last frame's
`color`, so it runs before compose overwrites it; SSAO runs after rnlm_temporal, whose new
history length says where the guide has any strength (it computes nothing elsewhere).

With rnlm, compose is folded into the spatial filter (rnlm_spatial+compose: its dispatch writes
compose's colour from the lobes it filtered; RnlmSpatial.Params.fuse_compose=False keeps the
compose pass).

The temporal filters are followed by the antialiasing (resolve): compose writes `composed`
and resolve writes `color` and `display`, pixels filtered over their area (geometric, from
subsample rays; or, with the frame jitter, temporal: FrameSettings.frame_jitter).

Each pass is asked whether this scene and these settings need it; the passes
that run, and their GL-timed milliseconds, are reported per frame.
"""
from __future__ import annotations

import functools
import math
import os
import time
import warnings
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from . import capacity
from .buffers import (BufferPool, material_indices, part_view, read_depth_in_normal, unpack_position,
                      unpack_surface, write_depth_in_normal)
from .errors import MglGiError, SceneWarning
from .gl.context import create_context, is_software_renderer, make_current, release_context
from .gl.dispatch import ShaderCache
from .gl.timing import PassTimer
from .graph import FRAME_OUTPUTS, FrameGraph, History
from .jitter import jitter_uniforms
from .passes.base import FrameContext, FrameSettings, RenderPass
from .passes.compose import Compose
from .passes.pathtrace import Pathtrace
from .passes.prepass import Prepass
from .passes.rnlm_spatial import DENOISED, RnlmSpatial
from .passes.rnlm_temporal import RnlmTemporal
from .passes.rnlm_young import RnlmYoung
from .passes.ssao import Ssao
from .passes.ssdo import Ssdo
from .passes.svgf_atrous import SvgfAtrous
from .passes.svgf_temporal import SvgfTemporal
from .passes.svgf_variance import SvgfVariance
from .passes.resolve import RESOLVING_DENOISERS, Resolve
from .scene import model as m
from .scene.codegen import scene_code
from .scene.features import scene_features
from .scene.load import scene_warnings
from .scene.gpu import camera_uniforms, pack_scene, scene_extent
from .settings import DEFAULT_DENOISER, DENOISERS, LIMITS, check, check_frame_settings, frame_settings  # noqa: F401
RECONSTRUCTION_PASSES = (Ssdo, RnlmTemporal, RnlmYoung, Ssao, RnlmSpatial)
SVGF_PASSES = (SvgfTemporal, SvgfVariance, SvgfAtrous)

# Buffers the reconstruction writes that are worth saving as AOVs (the CLI's --aov).
EXTRA_AOVS = ("confidence", "history_length", "variance", "ao", "do", "denoised_diffuse", "denoised_specular")


def build_passes(denoise: str, params: dict | None = None) -> list[RenderPass]:
    """The passes in frame order, before pass selection.

    `params` maps a pass name to its Params (e.g. {"ssao": Ssao.Params(enabled=False)}).
    """
    if denoise not in DENOISERS:
        raise MglGiError(f"unknown denoiser '{denoise}' (choose from {', '.join(DENOISERS)})")
    params = dict(params or {})
    classes: list = [Prepass, Pathtrace]
    if denoise == "rnlm":              # the paper's reconstruction
        classes += list(RECONSTRUCTION_PASSES)
    elif denoise == "svgf":            # the baseline of Schied et al. 2017, on diffuse and specular
        classes += list(SVGF_PASSES)
    elif denoise == "oidn":            # a CPU step on `radiance` (optional dependency pyoidn)
        from .passes.oidn import Oidn
        classes.append(Oidn)
    classes.append(Compose)
    if denoise in RESOLVING_DENOISERS:  # antialiasing: geometric, or temporal with the frame jitter
        classes.append(Resolve)
    known = {c.name for c in (Prepass, Pathtrace, Compose, Resolve) + RECONSTRUCTION_PASSES + SVGF_PASSES}
    unknown = sorted(set(params) - known)
    if unknown:
        raise MglGiError(f"parameters for unknown pass(es) {', '.join(unknown)} (passes: {', '.join(sorted(known))})")
    for c in classes:
        given = params.get(c.name)
        if given is not None and not isinstance(given, c.Params):
            raise MglGiError(f"pass_params['{c.name}']: expected {c.__name__}.Params(...), found {given!r}")
    return [c(params.get(c.name)) for c in classes]


def select_passes(passes: list[RenderPass], features, settings) -> list[RenderPass]:
    """The passes this scene and these settings need (each pass's `needed`), in frame order,
    linked: compose hands its colour to the antialiasing (resolve) when that runs, and is
    folded into the spatial RNLM (which directly precedes it) where it remodulates that
    pass's output (RnlmSpatial.Params.fuse_compose): one dispatch instead of two, the lobes
    not written and read back (passes/rnlm_spatial.py)."""
    chosen = [p for p in passes if p.needed(features, settings)]
    compose = next((p for p in chosen if isinstance(p, Compose)), None)
    if compose is not None:
        compose.to_resolve = any(isinstance(q, Resolve) for q in chosen)
    for p in chosen:
        if isinstance(p, RnlmSpatial):
            folds = (compose is not None and p.params.fuse_compose and compose.remodulates(settings)
                     and compose.sources(settings) == tuple(b.name for b in DENOISED))
            p.compose = compose if folds else None
            if folds:
                chosen.remove(compose)
            break
    return chosen


# Renders of frame 0 with other random numbers that `--warmup auto` puts before a still scene's
# frame 0 (Renderer.still_repeats): issue 13's "16"; measured by tools/bench_still_warmup.py.
STILL_WARMUP = 16


@dataclass
class FrameStats:
    frame: int
    passes: dict[str, float]
    total_ms: float
    wall_ms: float
    sample_pass: int = 0      # 0: the frame's own samples; k >= 1: a still frame's k-th warm-up render


@dataclass
class Pipeline:
    """Renders the frames of one scene at one size on one GL context.

    With `ctx` left as None the pipeline makes its own context and `release()` destroys
    it (and everything in it); a context passed in stays the caller's, and `release()`
    frees only what the pipeline made in it. `shaders` may be a ShaderCache to share
    between pipelines on one context (the viewer's); its programs then stay the
    caller's too. The size is checked against the GL driver's limits and the buffers'
    memory against what is free before anything is allocated. A context manager:
    `with Pipeline(...) as p:` releases on exit.
    """
    scene: m.Scene
    settings: FrameSettings
    ctx: object = None
    pass_params: dict | None = None
    passes: list = field(default_factory=list)
    free_camera: bool = False   # the caller drives the camera (render_frame(camera=...)): it moves
    shaders: ShaderCache | None = None
    backend: str | None = None  # of the context made when ctx is None (gl.context.BACKENDS)
    # Buffers read after a frame besides `color` and `display` (AOVs): they are the last in
    # the frame to use their texture, transient buffers share textures (FrameGraph.shared_storage), and
    # a buffer no pass reads may be left out (Reflection.write_if_read). None: every buffer
    # keeps its own and is made (the viewer shows any of them; tests read them all).
    keep: tuple | None = None

    def __post_init__(self):
        if not isinstance(self.scene, m.Scene):
            raise MglGiError(f"scene: expected a Scene (mgl_gi.load_scene(path)), found {type(self.scene).__name__}")
        if not isinstance(self.settings, FrameSettings):
            raise MglGiError(f"settings: expected FrameSettings (mgl_gi.settings.frame_settings(...)), "
                             f"found {type(self.settings).__name__}")
        check_frame_settings(self.settings)
        if self.ctx is not None and not hasattr(self.ctx, "texture"):
            raise MglGiError(f"ctx: expected a moderngl.Context or None, found {type(self.ctx).__name__}")
        # build the passes before any GL work: bad pass parameters fail without a context
        passes = build_passes(self.settings.denoise, self.pass_params)
        self._released = False
        self._owns_ctx, self._owns_shaders = self.ctx is None, self.shaders is None
        self.ctx = self.ctx or create_context(backend=self.backend)
        try:
            make_current(self.ctx)
            self.features = scene_features(self.scene)
            self._depth_unit = float(scene_extent(self.scene))   # camera.glsl u_depth_unit
            self._objects_move = any(any(v != 0 for v in o.velocity) for o in self.scene.objects)
            self._last_render = None      # (frame, sample_pass, camera) of the last render_frame
            if self.free_camera:    # select the reprojecting passes even if the file's camera is still
                self.features = replace(self.features, has_motion=True)
            self.passes = select_passes(passes, self.features, self.settings)
            self.graph = FrameGraph(self.passes, self.features, self.settings, self._kept())  # refuses a broken one
            self._check_capacity()                # before the pool allocates the graph's buffers
            self.buffers = BufferPool(self.ctx, self.settings.width, self.settings.height, self.graph.specs,
                                      self.settings.precision, self._shared_storage())
            self.histories = {name: History(name, self.buffers, names)
                              for name, names in self.graph.histories().items()}
            self._set_views()
            self.shaders = self.shaders or ShaderCache(self.ctx)
            self.timer = PassTimer(self.ctx)
        except BaseException:
            if self._owns_ctx:
                release_context(self.ctx)
            raise
        self.scene_code = scene_code(self.scene)      # the scene's generated GLSL (static for a pipeline)
        self._ssbos: dict[int, object] = {}
        self._uploaded: dict[int, object] = {}
        self._max_ssbo = int(self.ctx.info.get("GL_MAX_SHADER_STORAGE_BLOCK_SIZE", 1 << 27))

    def _kept(self):
        return None if self.keep is None else FRAME_OUTPUTS + tuple(self.keep)

    def _shared_storage(self) -> dict[str, str] | None:
        kept = self._kept()
        return None if kept is None else self.graph.shared_storage(self.settings.precision, kept)

    def memory_needed(self) -> tuple[int, int, str]:
        """(bytes of the image buffers, bytes of reading each back once, a description): the
        textures of the buffers the frame graph declares (history pairs twice, shared storage
        once), plus the fragment entry's 8-bit framebuffer."""
        g = self.graph
        stored, readback = g.bytes_per_pixel(self.settings.precision, self._kept()), g.readback_bytes_per_pixel()
        pixels = self.settings.width * self.settings.height
        return pixels * (stored + 1), pixels * readback, f"{len(g.specs)} buffers, {stored + 1} bytes a pixel"

    def _check_capacity(self):
        from .gl.memory import gpu_memory_free
        s = self.settings
        capacity.check_image_size(s.width, s.height, self.ctx.info)
        device, host, what = self.memory_needed()
        software = is_software_renderer(self.ctx)
        capacity.check_memory(s.width, s.height, device, host, software,
                              None if software else gpu_memory_free(self.ctx),
                              capacity.host_memory_available(), what)

    def _alive(self):
        if self._released:
            raise MglGiError("this Pipeline was released: make a new one to render again")
        make_current(self.ctx)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.release()
        return False

    @property
    def pass_names(self) -> list[str]:
        return [p.name for p in self.passes]

    def _set_views(self):
        """The pool's computed G-buffer quantities (mgl_gi/buffers.py), from the last frame's
        camera and scene tables."""
        self._view_state = {}

        def surface(pool):
            objects, materials = self._view_state["tables"]
            if "material_id" in pool:                       # meshes: a part's material per pixel
                index = np.rint(pool.read("material_id")[..., 0]).astype(np.int64)
            else:
                index = material_indices(pool.read("object_id"), objects)
            return unpack_surface(index, materials)
        readers = {
            "depth": read_depth_in_normal,
            "position": lambda pool: unpack_position(pool.read("depth"), self._view_state["camera"]),
            "albedo": lambda pool: surface(pool)[0],
            "material": lambda pool: surface(pool)[1],
        }
        writers = {"depth": write_depth_in_normal}
        for view in self.graph.views.values():
            if not all(s in self.buffers for s in view.sources):
                continue
            if view.part is not None:          # a channel range of its source (history_diffuse)
                self.buffers.set_view(view, *part_view(view))
            else:
                self.buffers.set_view(view, readers[view.name], writers.get(view.name))

    def _upload_scene(self, frame: int):
        packed = pack_scene(self.scene, frame)
        self._view_state["tables"] = (packed.objects, packed.materials)
        for binding, arr in packed.storage().items():
            if self._uploaded.get(binding) is arr:     # static mesh data: uploaded once
                continue
            self._uploaded[binding] = arr
            data = arr.tobytes()
            if len(data) > self._max_ssbo:
                raise MglGiError(f"the scene's storage buffer {binding} needs {len(data) >> 20} MiB, more than "
                                 f"this GL driver allows ({self._max_ssbo >> 20} MiB): use fewer triangles")
            buf = self._ssbos.get(binding)
            if buf is None or buf.size != len(data):
                if buf is not None:
                    buf.release()
                buf = self.ctx.buffer(data)
                self._ssbos[binding] = buf
            else:
                buf.write(data)
        self._upload_textures(packed.textures)
        return {"u_num_objects": packed.num_objects, "u_num_lights": packed.num_lights,
                "u_env_radiance": tuple(map(float, self.scene.environment.radiance)),
                "u_scene_eps": float(packed.scene_eps), **packed.light_uniforms(), **packed.mesh_uniforms()}

    def _upload_textures(self, images: list) -> None:
        """The meshes' base-colour textures as one texture array (`u_mesh_textures`, half-float
        linear RGBA, layers padded to the largest), made once per set of images."""
        key = tuple(id(a) for a in images)
        if getattr(self, "_texture_key", ()) == key:
            return
        old = getattr(self, "_texture_array", None)
        if old is not None:
            old.release()
        self._texture_array, self._texture_key = None, key
        if not images:
            return
        w, h = max(a.shape[1] for a in images), max(a.shape[0] for a in images)
        data = np.zeros((len(images), h, w, 4), np.float16)
        for i, a in enumerate(images):
            data[i, :a.shape[0], :a.shape[1], :3] = a
            data[i, :a.shape[0], :a.shape[1], 3] = 1.0
        tex = self.ctx.texture_array((w, h, len(images)), 4, data.tobytes(), dtype="f2")
        tex.filter = (self.ctx.NEAREST, self.ctx.NEAREST)      # sampled by hand (texelFetch)
        self._texture_array = tex

    def frame_context(self, frame: int, camera: m.CameraState | None = None,
                      previous_camera: m.CameraState | None = None, progress=None,
                      sample_pass: int = 0) -> FrameContext:
        scene_uniforms = self._upload_scene(frame)
        if camera is None:
            camera, previous_camera = self.scene.camera.at(frame), self.scene.camera.at(frame - 1)
        repeat = self._is_repeat(frame, camera, sample_pass)
        if repeat:                    # the same view as the render before: no motion
            previous_camera = camera
        cams = camera_uniforms(camera, previous_camera if previous_camera is not None else camera)
        # a repeat's previous render was this frame, with this frame's jitter
        cams.update(jitter_uniforms(frame, self.settings.frame_jitter, previous_frame=frame if repeat else None))
        cams["u_depth_unit"] = self._depth_unit
        self._view_state["camera"] = cams
        textures = {"u_mesh_textures": self._texture_array} if getattr(self, "_texture_array", None) else {}
        return FrameContext(self.ctx, self.shaders, self.buffers, dict(self._ssbos), scene_uniforms, cams,
                            frame, self.settings, self.features,
                            defines={**self.features.defines(), **self.buffers.format_defines()},
                            histories=self.histories, progress=progress, scene_textures=textures,
                            scene_code=self.scene_code, sample_offset=sample_pass * self.settings.spp,
                            repeat=repeat)

    def still_at_frame_zero(self) -> bool:
        """Whether frame 0 may be repeated as a still (a warm-up with other random numbers):
        no object moves, and the file's camera is held before frame 0 (a camera path starts
        from rest there), so a repeat shows exactly the same view. A scene whose objects move
        has no such moment: their motion vectors would say they moved."""
        return not self._objects_move and self.scene.camera.at(-1) == self.scene.camera.at(0)

    def _is_repeat(self, frame: int, camera: m.CameraState, sample_pass: int) -> bool:
        """Whether rendering `frame` now repeats the render before it with other random numbers
        and nothing in the scene moved (no object has a velocity; the same camera): then the
        history holds the same view, and a temporal filter may take it as one more frame."""
        last = self._last_render
        return (last is not None and last[0] == frame and last[1] != sample_pass and last[2] == camera
                and not self._objects_move)

    def render_frame(self, frame: int, camera: m.CameraState | None = None,
                     previous_camera: m.CameraState | None = None, progress=None,
                     sample_pass: int = 0) -> FrameStats:
        """Runs every selected pass for one frame; the results stay in `self.buffers`.

        The camera is the scene's at `frame` and `frame - 1` (motion vectors, reprojection)
        unless `camera` is given (an interactive viewer); then `previous_camera` is last
        frame's camera, or `camera` itself (no camera motion) when left out. `progress`, if
        given, is called after each sample of the path tracer. `sample_pass` k picks the path
        tracer's sample indices k * spp .. (k + 1) * spp - 1 of the frame (0: its own).
        """
        t0 = time.perf_counter()
        self._alive()
        check("frame", frame)
        sample_pass = _check_sample_pass(sample_pass, self.settings.spp)
        fc = self.frame_context(frame, camera, previous_camera, progress, sample_pass)
        self._last_render = (frame, sample_pass, camera if camera is not None else self.scene.camera.at(frame))
        for p in self.passes:
            with self.timer.measure(p.name, cpu=getattr(p, "cpu", False)):
                p.run(fc)
        self.ctx.finish()
        passes = self.timer.collect()
        return FrameStats(frame, passes, sum(passes.values()), (time.perf_counter() - t0) * 1e3, sample_pass)

    def read(self, name: str) -> np.ndarray:
        """A buffer after the frame, H x W x C (a shared one only while it holds its own contents)."""
        self._alive()
        return self.buffers.read(name)

    def reset_history(self):
        """Forgets the temporal state: the next frame starts the history afresh."""
        for h in self.histories.values():
            h.reset()
        self.buffers.forget_writes()
        self._last_render = None

    def allow_camera_motion(self) -> None:
        """The caller drives the camera from now on (render_frame(camera=...)): select the
        reprojecting variants, as `free_camera=True` does, and restart the history once if
        they were not selected before."""
        if not self.features.has_motion:
            self.free_camera = True
            self.features = replace(self.features, has_motion=True)
            graph = FrameGraph(self.passes, self.features, self.settings, self._kept())
            if graph.specs != self.graph.specs or graph.histories() != self.graph.histories():
                raise MglGiError("a camera from code needs the moving-camera frame graph, which declares other "
                                 "buffers than this scene's still one: make the Pipeline with free_camera=True")
            self.graph = graph
            self.reset_history()

    def release(self):
        """Frees the buffers, the scene's storage buffers and (if this pipeline made them) the
        programs and the GL context. Releasing twice is harmless; rendering after it is an error."""
        if self._released:
            return
        self._released = True
        make_current(self.ctx)
        self.buffers.release()
        for p in self.passes:
            p.release()
        for b in self._ssbos.values():
            b.release()
        self._ssbos.clear()
        self._uploaded.clear()
        if getattr(self, "_texture_array", None) is not None:
            self._texture_array.release()
            self._texture_array = None
        if self._owns_shaders:
            self.shaders.release()
        if self._owns_ctx:
            release_context(self.ctx)


AOV_BUFFERS = ("albedo", "normal", "depth", "motion", "diffuse", "specular", "position", "emission", "object_id")


class Renderer:
    """The Python API: render a scene's frames into NumPy arrays.

        scene = mgl_gi.load_scene("scenes/cornell.toml")
        with mgl_gi.Renderer(scene, width=160, height=90, spp=16) as r:
            out = r.render(frame=0)  # dict: color (HxWx3 float32 linear), display (HxWx3 uint8), AOVs
            out = r.render(1, camera=mgl_gi.Camera((0, 1, 3.5), (0, 1, 0)))   # a camera from code
            r.reset()                # forget the history (a cut)
            r.stats                  # per-frame pass timings

    `scene` is a Scene (mgl_gi.load_scene) or the path of a scene file. Arguments left as
    None come from the scene file's [render] table; every value is checked against the
    limits the scene file and the CLI use (mgl_gi.settings.LIMITS), with the same messages
    (MglGiError). `denoise` is one of DENOISERS: "rnlm" (the paper's reconstruction; render
    frames in order for temporal reuse), "none" (the raw path tracer's estimate), "svgf",
    "oidn"; left as None it follows `settings.default_denoiser` (rnlm at 1 spp, none for
    more: a reference is not filtered). `jitter` left as None follows
    `settings.default_jitter` (on when spp > 1, a box filter), `frame_jitter` (the frame's
    Halton subpixel offset for the G-buffer, mgl_gi/jitter.py) `settings.default_frame_jitter`.
    `pass_params` maps pass
    names to their Params. With `ctx` left as None the renderer makes its own GL context
    and `release()` (or leaving the `with` block) destroys it; a context passed in stays
    the caller's. `backend` picks the headless context made when `ctx` is None: "auto"
    (EGL, else OSMesa), "egl", "osmesa" or "default"; None reads MGL_GI_BACKEND. A
    released renderer refuses to render.

    `aovs`: the buffers you will read after a frame besides `color` and `display`. Left as
    None, every buffer of the frame keeps its own texture and stays readable (as the tests
    and the viewer need); a tuple (`aovs=()` for the beauty alone, as the CLI's PNG output)
    lets buffers that never live at the same time share storage and leaves out what no
    pass reads (tools/frame_graph.py prints the bytes per pixel of both; docs/architecture.md).
    """

    def __init__(self, scene: m.Scene | str | os.PathLike, width: int | None = None, height: int | None = None,
                 spp: int | None = None, bounces: int | None = None, seed: int | None = None,
                 denoise: str | None = None, jitter: bool | None = None, exposure: float = 0.0,
                 tonemap: str = "clamp", ctx: Any = None, precision: str = "full",
                 pass_params: dict[str, Any] | None = None, backend: str | None = None,
                 aovs: tuple[str, ...] | None = None, frame_jitter: bool | None = None) -> None:
        if ctx is not None and backend is not None:
            raise MglGiError("give Renderer a ctx or a backend to make one with, not both")
        scene = _as_scene(scene)
        overrides = {"width": width, "height": height, "spp": spp, "bounces": bounces, "seed": seed}
        scene = scene.with_render(**{k: check(k, v) for k, v in overrides.items() if v is not None})
        self.scene = scene
        self.settings = frame_settings(scene.render, denoise=denoise, jitter=jitter, exposure=exposure,
                                       tonemap=tonemap, precision=precision, frame_jitter=frame_jitter)
        for text in scene_warnings(scene):
            warnings.warn(text, SceneWarning, stacklevel=2)
        if isinstance(aovs, str):
            aovs = (aovs,)
        self.aovs = None if aovs is None else _check_aovs(aovs)
        self.pipeline = Pipeline(scene, self.settings, ctx, pass_params, backend=backend, keep=self.aovs)
        self.stats: list[FrameStats] = []
        self.on_sample = None            # called after each path-traced sample (progress bars)
        self._last_frame: int | None = None
        self._last_camera: m.CameraState | None = None

    @property
    def ctx(self) -> Any:
        """The moderngl context the renderer draws with."""
        return self.pipeline.ctx

    def render(self, frame: int | None = None, camera: m.CameraState | None = None,
               aovs: tuple[str, ...] | str | None = None, sample_pass: int = 0) -> dict[str, np.ndarray]:
        """Renders one frame; returns `color`, `display` and the requested AOV buffers (those
        the selected passes made; a name no pass can make is an error).

        `frame` numbers the frame: it picks the random numbers, the scene's moving objects
        and, without `camera`, the point of the scene file's camera path. Left as None it is
        the frame after the previous call's (0 for the first call and after `reset()`), so
        `render()` in a loop renders a sequence. The temporal filters reuse their history
        when `frame` is the previous call's frame + 1 (render frames in order); any other
        frame starts the history afresh, as after `reset()`.

        `camera` (an `mgl_gi.Camera`, or a camera state from `scene.camera.at(f)`) replaces
        the file's camera for this frame. The previous call's camera (given or the file's)
        feeds the motion vectors and the reprojection, so a camera moved from code between
        calls is filtered like a camera path. The first frame, or one after a jump in
        `frame`, has no camera motion (its own camera as the previous one). Giving a camera
        to a renderer of a scene whose camera does not move switches the reconstruction to
        its moving-camera variant (reprojection; the history restarts once).

        `aovs` left as None: the ones the Renderer keeps (its `aovs` argument), or AOV_BUFFERS
        when it keeps all; a buffer a lean Renderer does not keep may share its storage with
        one written later in the frame, and asking for it then is an error.

        `sample_pass` k >= 1 renders the frame with the path tracer's sample indices
        k * spp .. (k + 1) * spp - 1 instead of its own 0 .. spp - 1: other random numbers, as
        the warm-up of a still frame needs (`warmup_plan`). In a still scene the temporal
        filters take such a repeat of a frame as one more frame of their history.
        """
        if aovs is None:
            aovs = self.aovs if self.aovs is not None else AOV_BUFFERS
        if isinstance(aovs, str):
            aovs = (aovs,)
        _check_aovs(aovs)
        if self.pipeline._released:
            raise MglGiError("this Renderer was released: make a new one to render again")
        if frame is None:
            frame = 0 if self._last_frame is None else self._last_frame + 1
        frame = check("frame", frame)
        follows = self._last_frame is not None and frame == self._last_frame + 1
        if camera is not None:
            if not isinstance(camera, m.CameraState):
                raise MglGiError(f"camera: expected an mgl_gi.Camera (or scene.camera.at(frame)), "
                                 f"found {type(camera).__name__}")
            self.pipeline.allow_camera_motion()
            current = camera
            previous = self._last_camera if follows else camera
        else:
            current = self.scene.camera.at(frame)
            # (a repeat of the frame: Pipeline.frame_context takes the current camera as the previous)
            previous = self._last_camera if follows else self.scene.camera.at(frame - 1)
        self.stats.append(self.pipeline.render_frame(frame, camera=current, previous_camera=previous,
                                                     progress=self.on_sample, sample_pass=sample_pass))
        self._last_frame, self._last_camera = frame, current
        out = {"color": self.pipeline.read("color")[..., :3], "display": self.pipeline.read("display")[..., :3]}
        for name in aovs:
            if name in self.pipeline.buffers:
                arr = self.pipeline.read(name)
                out[name] = arr[..., :3] if arr.shape[-1] == 4 else (arr[..., 0] if arr.shape[-1] == 1 else arr)
        return out

    def save(self, path, out: dict | None = None, half: bool = False, extra_aovs: tuple[str, ...] = ()) -> None:
        """Writes the frame rendered last to `path` by its extension: .exr holds the beauty
        (R, G, B), coverage alpha (A), the AOV layers (albedo, normal, depth, motion, position,
        object_id, diffuse, specular, emission), `noisy` (the raw estimate) when a filter ran,
        and a header with the settings and the camera (worldToCamera, worldToNDC), every layer
        as docs/exr-layers.md lists it; `half` stores half floats (positions, depths and ids
        stay float32); `extra_aovs` adds reconstruction buffers (EXTRA_AOVS). .png writes the
        displayed sRGB image, .npy the linear beauty. `out` (what render() returned) saves
        reading buffers back again. Atomic: nothing half-written; errors are one line."""
        from .output import write_frame
        unknown = [a for a in extra_aovs if a not in known_buffers()]
        if unknown:
            raise MglGiError(f"extra_aovs: unknown buffer(s) {', '.join(map(repr, unknown))} "
                             f"(for example: {', '.join(EXTRA_AOVS)})")
        if self._last_frame is None:
            raise MglGiError("save: nothing rendered yet (call render() first)")
        if self.pipeline._released:
            raise MglGiError("this Renderer was released: make a new one to render again")
        write_frame(path, self, out, half=half, extra_aovs=extra_aovs)

    @property
    def camera(self) -> m.CameraState | None:
        """The camera of the frame rendered last (None before the first call and after reset())."""
        return self._last_camera

    @property
    def frame(self) -> int | None:
        """The frame rendered last (None before the first call and after reset())."""
        return self._last_frame

    def warmup_frames(self, start: int, warmup: int | str = "auto") -> range:
        """The frames along the camera path to render (and not keep) before frame `start`, so
        that the filters' history at `start` is what a sequence from frame 0 would give it:
        the denoiser's warm-up rule. "auto": none for a filter without history (denoise
        "none", "oidn"); for the temporal filters the frames their history reaches back under
        motion (rnlm's `n_max`, svgf's `max_history`: 32 frames, after which older frames
        weigh little: tools/bench_frame_range.py measures what is left), and every frame from
        0 for rnlm in a still scene, whose history is a progressive average of all frames with
        no cap. An integer renders that many (at most `start`); 0 starts the history cold at
        `start`, as a cut does. A still scene's warm-up also renders frame 0 again first
        (`still_repeats`); `warmup_plan` gives both in order."""
        start = check("frame", start)
        if warmup == "auto":
            reach = self.history_reach()
            count = start if reach is None else min(start, reach)
        elif isinstance(warmup, int) and not isinstance(warmup, bool) and warmup >= 0:
            count = min(start, warmup)
        else:
            raise MglGiError(f"warmup: expected 'auto' or a number of frames >= 0, found {warmup!r}")
        return range(start - count, start)

    def still_repeats(self, start: int, warmup: int | str = "auto") -> int:
        """How many times the warm-up renders frame 0 with other random numbers (sample passes
        1 .. n) before the frames of `warmup_frames(start, warmup)`: there is no camera path
        before frame 0, and where frame 0 is a still moment (no object moves; the camera,
        moving or not, is held before frame 0: `Pipeline.still_at_frame_zero`) a repeat of
        frame 0 is as good a frame of history as any. "auto":
        STILL_WARMUP (16) when the warm-up reaches back to frame 0, so that frame 0 of a
        still scene, and any range starting at frame 32 or earlier, carries the history a
        full run from frame 0 has (a full run starts with the same repeats: its frames are
        those of the range bit for bit); an integer N: what the path before `start` lacks of N
        renders (N - start, when positive). 0 where objects move or without a temporal filter
        whose history takes repeats (rnlm and svgf take them: svgf's colour
        average weighs its last frames by alpha 0.2 however long its history, so 16 repeats
        bring it to its steady state; oidn and none keep no history)."""
        frames = self.warmup_frames(start, warmup)
        if not self.pipeline.still_at_frame_zero() or self.history_reach() == 0 or frames.start != 0:
            return 0
        if warmup == "auto":
            return STILL_WARMUP
        return max(0, warmup - len(frames))

    def warmup_plan(self, start: int, warmup: int | str = "auto") -> list[tuple[int, int]]:
        """The warm-up before frame `start` in the order to render it: (frame, sample_pass)
        pairs for `render(frame, sample_pass=...)`, none of them kept: frame 0 again
        `still_repeats` times with sample passes 1, 2, ... (a still scene), then the frames
        of `warmup_frames` with their own samples (pass 0)."""
        repeats = self.still_repeats(start, warmup)
        return [(0, k) for k in range(1, repeats + 1)] + [(f, 0) for f in self.warmup_frames(start, warmup)]

    def history_reach(self) -> int | None:
        """How many frames back the filters' history reaches: 0 without a temporal filter, None
        for no limit (rnlm's progressive average in a still scene)."""
        for p in self.pipeline.passes:
            if p.name == "rnlm_temporal":
                if not p.params.reuse_history:
                    return 0
                return None if not self.pipeline.features.has_motion else int(math.ceil(p.params.n_max))
            if p.name == "svgf_temporal":
                return int(math.ceil(p.params.max_history))
        return 0

    def reset(self) -> None:
        """Forgets the temporal history (the filters' state) and the previous camera: the next
        frame is filtered as a first frame, with no camera motion. Use it at a cut, after
        moving the camera far, or to render the same frames again."""
        self.pipeline.reset_history()
        self._last_frame = self._last_camera = None

    def release(self) -> None:
        """Frees the GPU resources (and the context, if the renderer made it). Idempotent."""
        self.pipeline.release()

    def __enter__(self) -> "Renderer":
        return self

    def __exit__(self, *exc) -> bool:
        self.release()
        return False


def _check_sample_pass(sample_pass, spp: int) -> int:
    """sample_pass as an int >= 0 whose sample indices the RNG's counter holds (LIMITS "spp")."""
    most = LIMITS["spp"].maximum // spp - 1
    if isinstance(sample_pass, bool) or not isinstance(sample_pass, (int, np.integer)) \
            or not 0 <= sample_pass <= most:
        raise MglGiError(f"sample_pass: expected an integer in 0..{int(most)} (at {spp} spp: (sample_pass + 1) * spp "
                         f"sample indices must fit the RNG's counter, {LIMITS['spp'].maximum}), found {sample_pass!r}")
    return int(sample_pass)


def _check_aovs(aovs) -> tuple[str, ...]:
    known = known_buffers()
    unknown = [a for a in aovs if a not in known]
    if unknown:
        raise MglGiError(f"aovs: unknown buffer(s) {', '.join(map(repr, unknown))} "
                         f"(known: {', '.join(sorted(known))})")
    return tuple(aovs)


@functools.lru_cache(maxsize=1)
def known_buffers() -> frozenset[str]:
    """Every buffer some pass of some frame graph declares (the names an AOV may have)."""
    from dataclasses import fields as dc_fields
    from .scene.features import SceneFeatures
    everything = SceneFeatures(**{f.name: True for f in dc_fields(SceneFeatures)})
    names = set()
    for denoise in DENOISERS:
        if denoise == "oidn":                 # defines no buffer (and needs pyoidn to be built)
            continue
        settings = FrameSettings(1, 1, 1, 1, 0, False, denoise)
        on = {"ssao": Ssao.Params(enabled=True), "ssdo": Ssdo.Params(enabled=True)} if denoise == "rnlm" else None
        for p in build_passes(denoise, on):
            r = p.reflect(everything, settings)
            names |= set(r.specs) | set(r.views)
    return frozenset(names)


def _as_scene(scene) -> m.Scene:
    """A Scene as given, or loaded from a path; anything else is one clear line."""
    if isinstance(scene, m.Scene):
        return scene
    if isinstance(scene, (str, os.PathLike)):
        from .scene import load_scene
        return load_scene(scene)
    raise MglGiError(f"scene: expected a Scene (mgl_gi.load_scene(path)) or the path of a scene file, "
                     f"found {type(scene).__name__}")
