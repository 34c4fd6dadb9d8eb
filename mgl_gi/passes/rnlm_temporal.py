"""Stage 4: temporal recursive non-local means, eq. 2 (glsl/rnlm_temporal.glsl; oracle:
oracle/rnlm_temporal.py).

Design (measured in tools/eval_paper_claim.py, written down in the shader's header):
the recursion's state is e_k = (n e_{k-1}(p_k(i)) + S_k(i)) / (n + 1), the previous output at
the block-matched position fused with this frame's in-frame NLM estimate S_k. It runs
*before* the spatial filter and its output is what is fed back, so no display-filter bias
is baked into the history; a static scene (features.has_motion False) compiles the STATIC
variant: no reprojection search, progressive accumulation.
"""
from __future__ import annotations

from dataclasses import dataclass

from ..buffers import BufferSpec, register_buffer
from ..errors import MglGiError
from .base import FrameContext, RenderPass

# (name, components, dtype, format, doc); each history buffer has a "<name>_next" twin (ping-pong).
_HISTORY = [
    ("history_diffuse", 4, "f4", "rgba32f", "temporal RNLM output, demodulated diffuse (the recursion's state)"),
    ("history_specular", 4, "f4", "rgba32f", "temporal RNLM output, demodulated specular"),
    ("history_moments", 4, "f4", "rgba32f", "running luminance moments of the input: E[l_d], E[l_d^2], E[l_s], E[l_s^2]"),
    ("history_length", 2, "f4", "rg32f", "frames in the history (diffuse, specular), after confidence"),
    ("history_geometry", 4, "f4", "rgba32f", "world position and object id the history was made at (-1: sky)"),
    ("history_normal", 4, "f2", "rgba16f", "normal and roughness the history was made at"),
    ("variance", 2, "f4", "rg32f", "variance of the temporal estimate's luminance (diffuse, specular)"),
]
for _name, _c, _dt, _fmt, _doc in _HISTORY:
    register_buffer(BufferSpec(_name, _c, _dt, _fmt, _doc))
    register_buffer(BufferSpec(_name + "_next", _c, _dt, _fmt, _doc + " (being written)"))
register_buffer(BufferSpec("confidence", 2, "f4", "rg32f", "how well the reprojection matched, 0..1 (diffuse, specular)"))
register_buffer(BufferSpec("rnlm_guide", 4, "f4", "rgba32f", "3x3 block means of the history's luminance and their variance (d, var, s, var)"))

HISTORY_BUFFERS = tuple(h[0] for h in _HISTORY)


class RnlmTemporal(RenderPass):
    name = "rnlm_temporal"
    reads = ("position", "normal", "material", "motion", "object_id", "diffuse", "specular") + HISTORY_BUFFERS + ("rnlm_guide",)
    writes = tuple(b + "_next" for b in HISTORY_BUFFERS) + ("confidence",)

    @dataclass(frozen=True)
    class Params:
        inframe_radius: int = 1       # eq. 2's in-frame window eps(i): (2r+1)^2
        block_radius: int = 1         # NLM blocks (and the guide's): (2r+1)^2
        search_radius: int = 1        # block matching window in the previous frame: (2r+1)^2
        n_max: float = 32.0           # longest history under motion, frames
        n_max_spec: float = 4.0       # ... for the specular of a mirror (grows to n_max at rough_ref)
        rough_ref: float = 0.5        # roughness from which specular is reused/filtered like diffuse
        lam: float = 2.0              # in-frame neighbour strength at history length 0
        k_inframe: float = 1.0        # NLM bandwidth of the in-frame weights
        plane_sigma: float = 1.0      # in-frame plane distance scale, pixel footprints
        normal_power: float = 16.0    # in-frame normal weight exponent
        plane_tol: float = 1.0        # reprojection plane distance tolerance, pixel footprints
        normal_tol: float = 0.9       # reprojection: smallest cosine between normals
        subpixel_weight: float = 1.0  # BMA cost per px^2 away from the reprojected point
        radiance_weight: float = 0.1  # BMA cost per unit of noise-normalised block distance
        reject_z2: float = 16.0       # block distance (squared z-score) above which history fades
        k_ring: float = 8.0           # firefly cap without history: k x robust mean of the 3x3 block
        k_hist: float = 4.0           # firefly cap with history: mean + k sigma sqrt(n + 1)
        reuse_history: bool = True    # False: every frame restarts the history (the no-temporal
                                      # ablation: eq. 2's in-frame NLM alone, then the spatial filter)

        def __post_init__(self):
            for f in ("inframe_radius", "block_radius", "search_radius"):
                v = getattr(self, f)
                if not (isinstance(v, int) and 0 <= v <= 3):
                    raise MglGiError(f"rnlm_temporal.{f}: expected an integer in 0..3, got {v!r}")
            for f in ("n_max", "n_max_spec", "rough_ref", "k_inframe", "plane_sigma", "normal_power",
                      "plane_tol", "reject_z2", "k_ring", "k_hist"):
                if not getattr(self, f) > 0:
                    raise MglGiError(f"rnlm_temporal.{f}: expected a number > 0, got {getattr(self, f)!r}")
            if not isinstance(self.reuse_history, bool):
                raise MglGiError(f"rnlm_temporal.reuse_history: expected true or false, got {self.reuse_history!r}")
            if not 0.0 <= self.normal_tol < 1.0:
                raise MglGiError(f"rnlm_temporal.normal_tol: expected a number in [0, 1), got {self.normal_tol!r}")

    def needed(self, features, settings) -> bool:
        return settings.denoise == "rnlm"

    def defines(self, features, settings) -> dict:
        p = self.params
        d = {"INFRAME_RADIUS": p.inframe_radius, "BLOCK_RADIUS": p.block_radius, "SEARCH_RADIUS": p.search_radius}
        if not features.has_motion:
            d["STATIC"] = 1          # progressive accumulation, no reprojection search
        return d

    def uniforms(self) -> dict:
        p = self.params
        return {"u_n_max": p.n_max, "u_n_max_spec": p.n_max_spec, "u_rough_ref": p.rough_ref, "u_lambda": p.lam,
                "u_k_inframe": p.k_inframe, "u_plane_sigma": p.plane_sigma, "u_normal_power": p.normal_power,
                "u_plane_tol": p.plane_tol, "u_normal_tol": p.normal_tol, "u_subpixel_weight": p.subpixel_weight,
                "u_radiance_weight": p.radiance_weight, "u_reject_z2": p.reject_z2, "u_k_ring": p.k_ring,
                "u_k_hist": p.k_hist}

    def history_valid(self, fc: FrameContext) -> bool:
        """Whether the buffers hold this camera's previous frame (else the history restarts).

        A static scene accumulates whatever frames come; a moving one needs frame - 1.
        """
        last = fc.state.get("rnlm_temporal_frame")
        if last is None:
            return False
        return (not fc.features.has_motion) or fc.frame == last + 1

    def restarts(self, fc: FrameContext) -> bool:
        """Whether this frame starts the history afresh: no valid history, or reuse is off."""
        return not (self.params.reuse_history and self.history_valid(fc))

    def run(self, fc: FrameContext) -> None:
        s = fc.settings
        reset = self.restarts(fc)
        fc.state["rnlm_temporal_frame"] = fc.frame
        self.scene_call(fc).read(fc.buffers, *self.reads).write(fc.buffers, *self.writes).uniforms(
            u_reset=int(reset), **self.uniforms()).dispatch(s.width, s.height)
        for b in HISTORY_BUFFERS:
            fc.buffers.swap(b, b + "_next")
        # The block means of the new history: this frame's spatial filter and next frame's BMA.
        d = dict(fc.defines)
        d.update(self.defines(fc.features, fc.settings))
        d["GUIDE"] = 1
        fc.shaders.get(self.glsl_file, d).call().read(fc.buffers, "history_diffuse", "history_specular", "variance", "history_geometry",
                                                      "history_normal") \
            .write(fc.buffers, "rnlm_guide").dispatch(s.width, s.height)
