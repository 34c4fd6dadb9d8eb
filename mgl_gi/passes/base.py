"""The pass contract.

A pass is a small object with a name (= its module, its GLSL file in glsl/ and its
NumPy oracle in mgl_gi/oracle/), the buffers it reads and writes, its parameters
as a dataclass, `needed(features, settings)` for pass selection and `defines(...)`
for shader variants. The pipeline alone decides the order and calls `run`.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, ClassVar

from ..errors import MglGiError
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
    state: dict = field(default_factory=dict)     # per-pipeline state kept across frames (history)
    progress: Any = None                          # called after each path-traced sample, if set


@dataclass(frozen=True)
class SdfParams(PassParams):
    """Sphere tracing of SDF shapes (glsl/lib/sdf.glsl), for every pass that traces rays."""
    sdf_max_steps: int = param(256, integer(1), uniform=True)     # sphere-tracing step budget per object
    sdf_rel_eps: float = param(2e-4, positive, uniform=True)      # hit when the distance is below this fraction of t


class RenderPass:
    name: ClassVar[str] = ""
    reads: ClassVar[tuple[str, ...]] = ()
    writes: ClassVar[tuple[str, ...]] = ()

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

    @property
    def glsl_file(self) -> str:
        return f"{self.name}.glsl"

    def needed(self, features: SceneFeatures, settings: FrameSettings) -> bool:
        return True

    def defines(self, features: SceneFeatures, settings: FrameSettings) -> dict:
        return {}

    def program(self, fc: FrameContext):
        d = dict(fc.defines)
        d.update(self.defines(fc.features, fc.settings))
        return fc.shaders.get(self.glsl_file, d)

    def scene_call(self, fc: FrameContext):
        """A dispatch with the scene's buffers and the camera bound (for passes that trace rays)."""
        call = self.program(fc).call()
        for binding, buf in fc.scene_buffers.items():
            call.storage(binding, buf)
        return call.uniforms(**fc.scene_uniforms, **fc.camera_uniforms)

    def run(self, fc: FrameContext) -> None:
        raise NotImplementedError
