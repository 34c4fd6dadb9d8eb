"""The named image buffers that passes read and write (DESIGN.md's AOV names), and their formats."""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

PRECISIONS = ("full", "half")


@dataclass(frozen=True)
class BufferSpec:
    name: str
    components: int
    dtype: str          # moderngl dtype: f4 (float32), f2 (half), f1 (unorm8)
    glsl_format: str    # the image format qualifier the shaders use
    doc: str
    half_ok: bool = False  # may be stored as half floats (precision="half"); rgba only


_SPECS = [
    BufferSpec("position", 4, "f4", "rgba32f", "world position; w = 1 on a hit, 0 on the sky"),
    BufferSpec("normal", 4, "f4", "rgba32f", "world normal facing the camera; w = +1 front face, -1 back"),
    BufferSpec("depth", 1, "f4", "r32f", "view-space z, positive in front; 0 on the sky"),
    BufferSpec("albedo", 4, "f4", "rgba32f", "base colour"),
    BufferSpec("material", 4, "f4", "rgba32f", "roughness, metallic, specular, glossy flag"),
    BufferSpec("motion", 2, "f4", "rg32f", "pixels, current minus previous position"),
    BufferSpec("object_id", 1, "f4", "r32f", "object index; -1 on the sky"),
    BufferSpec("diffuse", 4, "f4", "rgba32f", "demodulated matte radiance (eq. 7)", half_ok=True),
    BufferSpec("specular", 4, "f4", "rgba32f", "demodulated glossy radiance (eq. 8)", half_ok=True),
    BufferSpec("emission", 4, "f4", "rgba32f", "emitted radiance at the primary hit, or the sky", half_ok=True),
    BufferSpec("radiance", 4, "f4", "rgba32f", "the path tracer's full estimate", half_ok=True),
    BufferSpec("color", 4, "f4", "rgba32f", "final linear colour"),
    BufferSpec("display", 4, "f1", "rgba8", "tone-mapped sRGB, 8 bit"),
]
BUFFERS: dict[str, BufferSpec] = {s.name: s for s in _SPECS}


def register_buffer(spec: BufferSpec) -> None:
    """Passes that add buffers (history, ao, ...) declare them here, once, at import time."""
    if spec.name in BUFFERS and BUFFERS[spec.name] != spec:
        raise ValueError(f"buffer {spec.name} already registered with another format")
    BUFFERS[spec.name] = spec


def half_spec(spec: BufferSpec) -> BufferSpec:
    """The half-float version of a buffer: rgba16f, NumPy float16 (about 3 significant digits, max 65504)."""
    return replace(spec, dtype="f2", glsl_format=spec.glsl_format.replace("32f", "16f"))


class BufferPool:
    """The textures of one image size, created on first use, addressed by buffer name.

    precision="half" stores the buffers marked `half_ok` (the radiance and filter
    buffers) as rgba16f; the G-buffer, moments and everything else stay 32-bit.
    Shaders learn the format from `format_defines()` (RADIANCE_FORMAT).
    """

    def __init__(self, ctx, width: int, height: int, precision: str = "full"):
        if precision not in PRECISIONS:
            raise ValueError(f"unknown precision '{precision}' (choose from {', '.join(PRECISIONS)})")
        self.ctx, self.width, self.height, self.precision = ctx, width, height, precision
        self._textures: dict = {}

    def spec(self, name: str) -> BufferSpec:
        """The buffer's format in this pool (half where precision="half" and the buffer allows it)."""
        spec = BUFFERS[name]
        return half_spec(spec) if self.precision == "half" and spec.half_ok else spec

    def format_defines(self) -> dict:
        """The #define that tells shaders the image format of the `half_ok` buffers."""
        return {"RADIANCE_FORMAT": "rgba16f" if self.precision == "half" else "rgba32f"}

    def bytes_per_pixel(self, names) -> tuple[int, int]:
        """(bytes per pixel of these buffers on the GL side, bytes per pixel of reading each back
        once as `read` returns it: float32, or uint8 for 8-bit buffers). Unknown names are skipped."""
        stored = readback = 0
        for name in set(names):
            if name not in BUFFERS:
                continue
            spec = self.spec(name)
            size = {"f1": 1, "f2": 2}.get(spec.dtype, 4)
            stored += spec.components * size
            readback += spec.components * (1 if spec.dtype == "f1" else 4)
        return stored, readback

    def __getitem__(self, name: str):
        if name not in self._textures:
            spec = self.spec(name)
            tex = self.ctx.texture((self.width, self.height), spec.components, dtype=spec.dtype)
            tex.filter = (self.ctx.NEAREST, self.ctx.NEAREST) if hasattr(self.ctx, "NEAREST") else tex.filter
            tex.repeat_x = tex.repeat_y = False
            self._textures[name] = tex
        return self._textures[name]

    def __contains__(self, name: str) -> bool:
        return name in self._textures

    def names(self):
        return list(self._textures)

    def swap(self, a: str, b: str) -> None:
        """Exchanges two buffers' textures (ping-pong of history buffers)."""
        self._textures[a], self._textures[b] = self[b], self[a]

    def read(self, name: str) -> np.ndarray:
        """The buffer as a NumPy array, H x W x C (row 0 at the top), float32 or uint8."""
        spec = self.spec(name)
        raw = self[name].read()
        dtype = np.uint8 if spec.dtype == "f1" else (np.float16 if spec.dtype == "f2" else np.float32)
        arr = np.frombuffer(raw, dtype=dtype).reshape(self.height, self.width, spec.components)
        return arr.astype(np.float32) if dtype == np.float16 else arr.copy()

    def write(self, name: str, data: np.ndarray) -> None:
        """Uploads an H x W x C (or H x W) array into the buffer."""
        spec = self.spec(name)
        data = np.asarray(data)
        if data.ndim == 2:
            data = data[..., None]
        if data.shape[:2] != (self.height, self.width) or data.shape[2] > spec.components:
            raise ValueError(f"buffer {name}: expected {self.height}x{self.width}x{spec.components}, got {data.shape}")
        if data.shape[2] < spec.components:
            pad = np.zeros((self.height, self.width, spec.components), dtype=data.dtype)
            pad[..., :data.shape[2]] = data
            data = pad
        dtype = np.uint8 if spec.dtype == "f1" else (np.float16 if spec.dtype == "f2" else np.float32)
        self[name].write(np.ascontiguousarray(data.astype(dtype)).tobytes())

    def release(self):
        for t in self._textures.values():
            t.release()
        self._textures.clear()
