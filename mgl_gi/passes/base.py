"""The pass contract.

A pass is a small object with a name (= its module, its GLSL file in glsl/ and its
NumPy oracle in mgl_gi/oracle/), its parameters (`Params`, validated at construction:
passes/params.py), `needed(features, settings)` for pass selection, `defines(...)` for
shader variants and `reflect(features, settings)`: the buffers it defines, reads and
writes (mgl_gi/graph.py), which the pipeline checks as a graph and every dispatch checks
against the shader's active uniforms. The pipeline alone decides the order and calls `run`.
A pass binds buffers only through `call` (GL) or `host_buffers` (CPU).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, ClassVar

from ..errors import MglGiError
from ..graph import HostBuffers, History, PassCall, Reflection
from ..scene.codegen import SCENE_TABLES_FILE
from ..scene.features import SceneFeatures
from .params import PassParams, integer, param, positive


@dataclass(frozen=True)
class FrameSettings:
    """What the pipeline decided for this render (after the command line overrode the file)."""
    width: int
    height: int
    spp: int
    bounces: int
    seed: int
    jitter: bool = False           # random point in the pixel per sample (references); else the centre
    denoise: str = "none"          # one of pipeline.DENOISERS
    exposure: float = 0.0
    tonemap: str = "clamp"
    precision: str = "full"        # "half": radiance and filter buffers as rgba16f (buffers.BufferPool)
    # The frame's Halton(2, 3) subpixel offset (mgl_gi/jitter.py) for the G-buffer and, without
    # `jitter`, its sample: the temporal filters then accumulate a box-filtered image
    frame_jitter: bool = False


@dataclass
class FrameContext:
    """Everything a pass needs to run one frame."""
    ctx: Any
    shaders: Any                   # gl.dispatch.ShaderCache
    buffers: Any                   # buffers.BufferPool
    scene_buffers: dict            # SSBO binding -> moderngl Buffer
    scene_uniforms: dict           # uniforms of the packed scene (counts, epsilon, sky)
    camera_uniforms: dict          # this frame's and the previous frame's camera
    frame: int
    settings: FrameSettings
    features: SceneFeatures
    defines: dict = field(default_factory=dict)   # the features' #defines, shared by all passes
    histories: dict = field(default_factory=dict) # pass name -> graph.History (temporal passes)
    progress: Any = None                          # called after each path-traced sample, if set
    scene_textures: dict = field(default_factory=dict)   # sampler uniform -> texture of the scene (mesh textures)
    ran: list = field(default_factory=list)       # the passes that have dispatched this frame, in order
    scene_code: dict = field(default_factory=dict)  # generated GLSL of the scene (scene/codegen.py), if any
    # The path tracer's first sample index: 0 for the frame's own samples, sample_pass * spp for
    # a warm-up render of a still frame (other random numbers than the frame's own; Renderer.render)
    sample_offset: int = 0
    # This render repeats the frame rendered last, with other random numbers, and nothing moved
    # between the two (no moving object; the camera where it was): the temporal filters take it
    # as one more frame of history even in a moving scene (a warm-up of frame 0: Renderer.warmup_plan)
    repeat: bool = False

    def note_ran(self, pass_name: str) -> None:
        if pass_name not in self.ran:
            self.ran.append(pass_name)

    def has_run(self, pass_name: str) -> bool:
        """Whether the pass has run in this frame (its outputs are this frame's)."""
        return pass_name in self.ran


def shadow_stop_on(enabled: bool, features: SceneFeatures) -> bool:
    """Whether a filter compiles SHADOW_STOP (glsl/lib/shadow.glsl): its `shadow_stop` parameter
    `enabled`, in a scene with a delta light (without one every code is 0 and the test never
    fires: the guide dispatch's fetch of the codes and the taps' tests are left out)."""
    return enabled and features.has_delta_light


def shadow_frames_for(shadow_frames: float, frame_jitter: bool) -> float:
    """The history length below which the filters stop at shadow edges (u_shadow_frames): the
    `shadow_frames` parameter on pixel centres; every history with the frame jitter. A centre
    sample is one side of an edge or the other, and a long history of it converges to that side,
    where the box-filtered image mixes both by the pixel's coverage: the filters' blur of the
    edge's own pixels then stands in for the pixel's area, and the stop would leave the edge
    aliased (paper_room held, 160x90, relMSE at 256 frames against a 4096-spp box reference:
    0.00192 stopping at every length, 0.00169 below 10 frames, 0.00167 without the stop). With
    the frame jitter the history averages the pixel's area itself, and the blur is bias: the stop
    at every length is lower at every frame count."""
    return float(shadow_frames) if not frame_jitter else 1e30


@dataclass(frozen=True)
class SdfParams(PassParams):
    """Sphere tracing of SDF shapes (glsl/lib/sdf.glsl), for every pass that traces rays."""
    sdf_max_steps: int = param(256, integer(1), uniform=True)     # sphere-tracing step budget per object
    sdf_rel_eps: float = param(2e-4, positive, uniform=True)      # hit when the distance is below this fraction of t


class RenderPass:
    name: ClassVar[str] = ""
    # The stage's other GLSL files (a second dispatch, a raster half), each named after the stage.
    more_glsl: ClassVar[tuple[str, ...]] = ()
    # Trace rays through the scene's generated code (mgl_gi/scene/codegen.py) where the scene has
    # one: SCENE_CODE defined and the generated files given to the preprocessor.
    scene_code: ClassVar[bool] = False
    # With scene_code: the stage's own GLSL file (not more_glsl) is compiled with SCENE_TABLES
    # where the scene has tables (glsl/lib/scene.glsl's accessors as the generated constants:
    # on llvmpipe a per-pixel-indexed buffer read is a gather per lane)
    scene_tables: ClassVar[bool] = False

    @dataclass(frozen=True)
    class Params(PassParams):
        pass

    def __init_subclass__(cls, **kw):
        super().__init_subclass__(**kw)
        if "Params" in cls.__dict__:       # its own Params: errors name the pass
            cls.Params.owner = cls.name

    def __init__(self, params: "RenderPass.Params | None" = None):
        if params is not None and not isinstance(params, self.Params):
            raise MglGiError(f"{self.name}: parameters must be {type(self).__name__}.Params, got {type(params).__name__}")
        self.params = params if params is not None else self.Params()
        self._reflections: dict = {}
        self._last_reflection = None

    @property
    def glsl_file(self) -> str:
        return f"{self.name}.glsl"

    @property
    def glsl_files(self) -> tuple[str, ...]:
        """Every GLSL file of the stage: its own, then `more_glsl`."""
        return (self.glsl_file,) + self.more_glsl

    def needed(self, features: SceneFeatures, settings: FrameSettings) -> bool:
        return True

    def defines(self, features: SceneFeatures, settings: FrameSettings) -> dict:
        return {}

    def reflect(self, features: SceneFeatures, settings: FrameSettings) -> Reflection:
        """The buffers this pass defines, reads and writes for these features and settings."""
        raise NotImplementedError

    def reflection(self, fc: FrameContext) -> Reflection:
        """reflect() for this frame's features and settings (cached: every dispatch asks)."""
        last = self._last_reflection
        if last is not None and last[0] is fc.features and last[1] is fc.settings:
            return last[2]
        key = (fc.features, fc.settings)
        if key not in self._reflections:
            self._reflections[key] = self.reflect(fc.features, fc.settings)
        self._last_reflection = (fc.features, fc.settings, self._reflections[key])
        return self._reflections[key]

    def program(self, fc: FrameContext, glsl_file: str | None = None, extra: dict | None = None):
        """This pass's shader (or another file of its stage) with the features', the pass's
        and `extra` #defines."""
        d = dict(fc.defines)
        d.update(self.defines(fc.features, fc.settings))
        d.update(extra or {})
        files = None
        if self.scene_code and fc.scene_code:
            d["SCENE_CODE"] = 1
            files = fc.scene_code
            if self.scene_tables and SCENE_TABLES_FILE in files and (glsl_file or self.glsl_file) == self.glsl_file:
                d["SCENE_TABLES"] = 1
        return fc.shaders.get(glsl_file or self.glsl_file, d, files)

    def call(self, fc: FrameContext, glsl_file: str | None = None, extra: dict | None = None) -> PassCall:
        """A checked dispatch of `program(fc, glsl_file, extra)`: buffers bound by name, as
        declared, with the scene's buffers and uniforms and this frame's camera (every reader
        of the G-buffer needs them: lib/gbuffer.glsl computes the position from the depth and
        the camera, the albedo and material from the scene's tables)."""
        call = PassCall(self.name, self.reflection(fc), self.program(fc, glsl_file, extra), fc)
        for binding, buf in fc.scene_buffers.items():
            call.storage(binding, buf)
        for uniform, texture in fc.scene_textures.items():
            call.read_texture(uniform, texture)
        return call.uniforms(**fc.scene_uniforms, **fc.camera_uniforms)

    def host_buffers(self, fc: FrameContext) -> HostBuffers:
        """The pool for a pass that works on the CPU: its declared buffers only."""
        return HostBuffers(self.name, self.reflection(fc), fc)

    def history(self, fc: FrameContext) -> History:
        """This pass's History (its reflect() declares history buffers)."""
        try:
            return fc.histories[self.name]
        except KeyError:
            raise MglGiError(f"{self.name}: no history in this pipeline (its reflect() declares no history "
                             f"buffer, or the pass is not in the graph)") from None

    def run(self, fc: FrameContext) -> None:
        raise NotImplementedError

    def release(self) -> None:
        """Frees GL objects the pass made itself, outside the pool (Pipeline.release calls it;
        none by default)."""
