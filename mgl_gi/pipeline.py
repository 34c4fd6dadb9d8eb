"""The frame graph: the only module that knows the order of the passes.

    prepass -> pathtrace -> [(ssao) -> (ssdo) -> rnlm_temporal -> rnlm_spatial] -> compose   denoise="rnlm"
    prepass -> pathtrace -> [svgf_temporal -> svgf_variance -> svgf_atrous]       -> compose   denoise="svgf"
    prepass -> pathtrace -> [oidn (CPU)]                                           -> compose   denoise="oidn"
    prepass -> pathtrace                                                           -> compose   denoise="none"

The reconstruction (denoise="rnlm"): the temporal RNLM (eq. 2) fuses the raw 1 spp input
with its own previous output and is the only recursive state; the spatial RNLM filters
that for display, fading as the history grows. Why temporal before spatial: a display
filter's bias then never enters the recursion, so a static view keeps converging
(tools/eval_paper_claim.py measures both claims). SSAO and SSDO (options, off by default:
measured, they do not lower the error for their cost) need only the G-buffer and, for
SSDO, last frame's `color`, so both run before compose overwrites it; they enter as
confidence-weighted guides of the spatial filter.

Each pass is asked whether this scene and these settings need it; the passes
that run, and their GL-timed milliseconds, are reported per frame.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

import numpy as np

from .buffers import PRECISIONS, BufferPool
from .errors import MglGiError
from .gl.context import create_context, make_current
from .gl.dispatch import ShaderCache
from .gl.timing import PassTimer
from .graph import FrameGraph, History
from .passes.base import FrameContext, FrameSettings, RenderPass
from .passes.compose import Compose
from .passes.pathtrace import Pathtrace
from .passes.prepass import Prepass
from .passes.rnlm_spatial import RnlmSpatial
from .passes.rnlm_temporal import RnlmTemporal
from .passes.ssao import Ssao
from .passes.ssdo import Ssdo
from .passes.svgf_atrous import SvgfAtrous
from .passes.svgf_temporal import SvgfTemporal
from .passes.svgf_variance import SvgfVariance
from .scene import model as m
from .scene.features import scene_features
from .scene.gpu import camera_uniforms, pack_scene
from .tonemap import tonemap

DENOISERS = ("rnlm", "none", "svgf", "oidn")
DEFAULT_DENOISER = "rnlm"
RECONSTRUCTION_PASSES = (Ssao, Ssdo, RnlmTemporal, RnlmSpatial)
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
    known = {c.name for c in (Prepass, Pathtrace, Compose) + RECONSTRUCTION_PASSES + SVGF_PASSES}
    unknown = sorted(set(params) - known)
    if unknown:
        raise MglGiError(f"parameters for unknown pass(es) {', '.join(unknown)} (passes: {', '.join(sorted(known))})")
    return [c(params.get(c.name)) for c in classes]


@dataclass
class FrameStats:
    frame: int
    passes: dict[str, float]
    total_ms: float
    wall_ms: float


@dataclass
class Pipeline:
    """Renders the frames of one scene at one size on one GL context."""
    scene: m.Scene
    settings: FrameSettings
    ctx: object = None
    pass_params: dict | None = None
    passes: list = field(default_factory=list)
    free_camera: bool = False   # the caller drives the camera (render_frame(camera=...)): it moves

    def __post_init__(self):
        tonemap(self.settings.tonemap)          # MglGiError naming the choices
        if self.settings.precision not in PRECISIONS:
            raise MglGiError(f"unknown precision '{self.settings.precision}' (choose from {', '.join(PRECISIONS)})")
        self.ctx = self.ctx or create_context()
        make_current(self.ctx)                  # the pool's textures are made here
        self.features = scene_features(self.scene)
        if self.free_camera:        # select the reprojecting passes even if the file's camera is still
            self.features = replace(self.features, has_motion=True)
        self.shaders = ShaderCache(self.ctx)
        self.passes = [p for p in build_passes(self.settings.denoise, self.pass_params)
                       if p.needed(self.features, self.settings)]
        self.graph = FrameGraph(self.passes, self.features, self.settings)    # refuses a broken graph
        self.buffers = BufferPool(self.ctx, self.settings.width, self.settings.height, self.graph.specs,
                                  self.settings.precision)
        self.histories = {name: History(name, self.buffers, names) for name, names in self.graph.histories().items()}
        self.timer = PassTimer(self.ctx)
        self._ssbos: dict[int, object] = {}
        self._uploaded: dict[int, object] = {}
        self._max_ssbo = int(self.ctx.info.get("GL_MAX_SHADER_STORAGE_BLOCK_SIZE", 1 << 27))

    @property
    def pass_names(self) -> list[str]:
        return [p.name for p in self.passes]

    def _upload_scene(self, frame: int):
        packed = pack_scene(self.scene, frame)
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
        return {"u_num_objects": packed.num_objects, "u_num_lights": packed.num_lights,
                "u_env_radiance": tuple(map(float, self.scene.environment.radiance)),
                "u_scene_eps": float(packed.scene_eps), **packed.mesh_uniforms()}

    def frame_context(self, frame: int, camera: m.CameraState | None = None,
                      previous_camera: m.CameraState | None = None, progress=None) -> FrameContext:
        scene_uniforms = self._upload_scene(frame)
        if camera is None:
            camera, previous_camera = self.scene.camera.at(frame), self.scene.camera.at(frame - 1)
        cams = camera_uniforms(camera, previous_camera if previous_camera is not None else camera)
        return FrameContext(self.ctx, self.shaders, self.buffers, dict(self._ssbos), scene_uniforms, cams,
                            frame, self.settings, self.features,
                            defines={**self.features.defines(), **self.buffers.format_defines()},
                            histories=self.histories, progress=progress)

    def render_frame(self, frame: int, camera: m.CameraState | None = None,
                     previous_camera: m.CameraState | None = None, progress=None) -> FrameStats:
        """Runs every selected pass for one frame; the results stay in `self.buffers`.

        The camera is the scene's at `frame` and `frame - 1` (motion vectors, reprojection)
        unless `camera` is given (an interactive viewer); then `previous_camera` is last
        frame's camera, or `camera` itself (no camera motion) when left out. `progress`, if
        given, is called after each sample of the path tracer.
        """
        t0 = time.perf_counter()
        make_current(self.ctx)
        fc = self.frame_context(frame, camera, previous_camera, progress)
        for p in self.passes:
            with self.timer.measure(p.name, cpu=getattr(p, "cpu", False)):
                p.run(fc)
        self.ctx.finish()
        passes = self.timer.collect()
        return FrameStats(frame, passes, sum(passes.values()), (time.perf_counter() - t0) * 1e3)

    def read(self, name: str) -> np.ndarray:
        make_current(self.ctx)
        return self.buffers.read(name)

    def reset_history(self):
        """Forgets the temporal state: the next frame starts the history afresh."""
        for h in self.histories.values():
            h.reset()
        self.buffers.forget_writes()

    def release(self):
        make_current(self.ctx)
        self.buffers.release()
        for b in self._ssbos.values():
            b.release()
        self._ssbos.clear()
        self._uploaded.clear()


AOV_BUFFERS = ("albedo", "normal", "depth", "motion", "diffuse", "specular", "position", "emission", "object_id")


class Renderer:
    """The Python API: render a scene's frames into NumPy arrays.

        scene = mgl_gi.load_scene("scenes/cornell.toml")
        r = mgl_gi.Renderer(scene, width=160, height=90, spp=16)
        out = r.render(frame=0)      # dict: color (HxWx3 float32 linear), display (HxWx3 uint8), AOVs
        r.stats                      # per-frame pass timings

    Arguments left as None come from the scene file's [render] table. `denoise` is one of
    DENOISERS: "rnlm" (the paper's reconstruction; render frames in order for temporal
    reuse), "none" (the raw path tracer's estimate), "svgf", "oidn"; left as None it is
    "rnlm" at 1 spp and "none" for more samples per pixel (a reference is not filtered).
    `jitter` left as None is on when spp > 1 (a box filter). `pass_params` maps pass names
    to their Params.
    """

    def __init__(self, scene: m.Scene, width=None, height=None, spp=None, bounces=None, seed=None,
                 denoise: str | None = None, jitter: bool | None = None, exposure: float = 0.0,
                 tonemap: str = "clamp", ctx=None, precision: str = "full", pass_params: dict | None = None):
        scene = scene.with_render(width=width, height=height, spp=spp, bounces=bounces, seed=seed)
        r = scene.render
        if jitter is None:
            jitter = r.spp > 1          # many samples per pixel: antialias them (a box filter)
        if denoise is None:             # 1 spp: the paper's reconstruction; many spp (a reference): as traced
            denoise = DEFAULT_DENOISER if r.spp == 1 else "none"
        self.scene = scene
        self.settings = FrameSettings(r.width, r.height, r.spp, r.bounces, r.seed, jitter, denoise, exposure, tonemap,
                                      precision)
        self.pipeline = Pipeline(scene, self.settings, ctx, pass_params)
        self.stats: list[FrameStats] = []
        self.on_sample = None            # called after each path-traced sample (progress bars)

    @property
    def ctx(self):
        return self.pipeline.ctx

    def render(self, frame: int = 0, aovs: tuple[str, ...] = AOV_BUFFERS) -> dict[str, np.ndarray]:
        """Renders one frame; returns `color`, `display` and the requested AOV buffers."""
        self.stats.append(self.pipeline.render_frame(frame, progress=self.on_sample))
        out = {"color": self.pipeline.read("color")[..., :3], "display": self.pipeline.read("display")[..., :3]}
        for name in aovs:
            if name in self.pipeline.buffers:
                arr = self.pipeline.read(name)
                out[name] = arr[..., :3] if arr.shape[-1] == 4 else (arr[..., 0] if arr.shape[-1] == 1 else arr)
        return out

    def release(self):
        self.pipeline.release()
