"""Image buffers: how a pass declares one (`BufferSpec`) and the pool that holds a graph's.

A buffer is declared once, by the pass that defines it (in its `reflect()`, see
mgl_gi/graph.py): its name (DESIGN.md's AOV names for the G-buffer and radiance), its GLSL
image format (which fixes the channels and the storage), what it holds, and two storage
choices: `half_ok` (stored as rgba16f when the pipeline runs with precision="half") and
`history` (a ping-pong pair: this frame's texture and the previous frame's, flipped by
the owning pass's `History`). The pool is built from the specs of the passes a pipeline
selected (`FrameGraph.specs`) and holds nothing else.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from .errors import MglGiError

PRECISIONS = ("full", "half")

# GLSL image format -> (channels, moderngl dtype): the formats the passes use.
FORMATS = {
    "rgba32f": (4, "f4"), "rg32f": (2, "f4"), "r32f": (1, "f4"),
    "rgba16f": (4, "f2"), "rg16f": (2, "f2"), "r16f": (1, "f2"),
    "rgba8": (4, "f1"),
    "rgba32ui": (4, "u4"),
}
_BYTES = {"f4": 4, "f2": 2, "f1": 1, "u4": 4}
_NUMPY = {"f4": np.float32, "f2": np.float16, "f1": np.uint8, "u4": np.uint32}


@dataclass(frozen=True)
class BufferSpec:
    """One buffer as its defining pass declares it."""
    name: str
    format: str             # GLSL image format (FORMATS): channels and storage
    doc: str                # what it holds, channel by channel
    half_ok: bool = False   # may be stored as half floats (precision="half"); rgba32f only
    history: bool = False   # a ping-pong pair kept across frames (the owning pass's History)
    packing: str | None = None   # stored packed (PACKINGS): read and write give the unpacked array

    def __post_init__(self):
        if self.format not in FORMATS:
            raise MglGiError(f"buffer {self.name}: unknown format '{self.format}' (known: {', '.join(FORMATS)})")
        if self.half_ok and self.format != "rgba32f":
            raise MglGiError(f"buffer {self.name}: half_ok is for rgba32f buffers, not {self.format}")
        if self.packing is not None and self.packing not in PACKINGS:
            raise MglGiError(f"buffer {self.name}: unknown packing '{self.packing}' (known: {', '.join(PACKINGS)})")

    @property
    def channels(self) -> int:
        return FORMATS[self.format][0]

    @property
    def dtype(self) -> str:
        """moderngl's dtype: f4 (float32), f2 (half), f1 (unorm8), u4 (uint32)."""
        return FORMATS[self.format][1]

    @property
    def bytes_per_pixel(self) -> int:
        """Storage per pixel, both textures of a history pair counted."""
        return self.channels * _BYTES[self.dtype] * (2 if self.history else 1)

    @property
    def readback_bytes_per_pixel(self) -> int:
        """Bytes per pixel of reading it back once (BufferPool.read: float32, or uint8 for 8 bit;
        a "halves" buffer reads back as two float32 values a channel)."""
        return self.channels * (1 if self.dtype == "f1" else 4) * (2 if self.packing == "halves" else 1)


@dataclass(frozen=True)
class ViewSpec:
    """A quantity of the G-buffer that is not stored but computed from stored buffers
    (`sources`): the position from the depth and the camera ray, the albedo and material
    from the object index and the scene's tables. Passes read it by name like a buffer (the
    dispatch binds its sources; lib/gbuffer.glsl computes it); Python reads it through the
    pool (`BufferPool.read`, with the function the pipeline gives it each frame). With `part`
    (first, end) it is instead channels first..end-1 of its one source as read (a packed buffer
    unpacked: history_diffuse, history_lobes' first half): read, written and read for the
    previous frame through that source (`part_view`)."""
    name: str
    sources: tuple[str, ...]
    channels: int
    doc: str
    part: "tuple[int, int] | None" = None


# ----------------------------------------------------------------- G-buffer packing ----
# The one NumPy twin of glsl/lib/gbuffer.glsl: how the packed G-buffer is stored and read.

OCT_BACK_OFFSET = 3.0      # an octahedral normal's x is stored + 3 where the back face was hit
OCT_NONE = 6.0             # x of "no normal" (the sky): read back as 0 0 0 0


def oct_encode(n: np.ndarray) -> np.ndarray:
    """Unit vectors (... x 3) as octahedral coordinates (... x 2) in [-1, 1] (Cigolle et al. 2014)."""
    n = np.asarray(n, np.float64)
    p = n[..., :2] / np.maximum(np.abs(n).sum(axis=-1, keepdims=True), 1e-20)
    sign = np.where(p >= 0.0, 1.0, -1.0)
    wrapped = (1.0 - np.abs(p[..., ::-1])) * sign
    return np.where(n[..., 2:3] >= 0.0, p, wrapped)


def oct_decode(e: np.ndarray) -> np.ndarray:
    """Octahedral coordinates (... x 2) back to unit vectors (... x 3)."""
    e = np.asarray(e, np.float64)
    z = 1.0 - np.abs(e[..., 0]) - np.abs(e[..., 1])
    sign = np.where(e >= 0.0, 1.0, -1.0)
    xy = np.where(z[..., None] < 0.0, (1.0 - np.abs(e[..., ::-1])) * sign, e)
    n = np.concatenate([xy, z[..., None]], axis=-1)
    return n / np.maximum(np.linalg.norm(n, axis=-1, keepdims=True), 1e-30)


def pack_normal(normal: np.ndarray) -> np.ndarray:
    """The G-buffer's normal (H x W x 4: xyz, w = +1 front face, -1 back; 0 on the sky) as
    stored (rg32f): octahedral (x, y), x + OCT_BACK_OFFSET on a back face, (OCT_NONE, 0) on
    the sky (a zero vector)."""
    normal = np.asarray(normal, np.float64)
    e = oct_encode(normal[..., :3])
    if normal.shape[-1] > 3:
        e[..., 0] += np.where(normal[..., 3] < 0.0, OCT_BACK_OFFSET, 0.0)
    sky = ~np.any(normal[..., :3] != 0.0, axis=-1)
    e[sky] = (OCT_NONE, 0.0)
    return e.astype(np.float32)


def unpack_normal(stored: np.ndarray) -> np.ndarray:
    """The stored normal (H x W x 2) as H x W x 4 (xyz, w = +1 / -1; 0 on the sky), float32."""
    e = np.asarray(stored, np.float64)[..., :2].copy()
    none = e[..., 0] > 0.5 * (OCT_BACK_OFFSET + 1.0 + OCT_NONE)
    back = ~none & (e[..., 0] > 0.5 * (1.0 + OCT_BACK_OFFSET))
    e[..., 0] -= np.where(back, OCT_BACK_OFFSET, 0.0)
    e[none] = 0.0
    out = np.concatenate([oct_decode(e), np.where(back, -1.0, 1.0)[..., None]], axis=-1)
    out[none] = 0.0
    return out.astype(np.float32)


def pack_normal_depth(normal: np.ndarray, depth: np.ndarray) -> np.ndarray:
    """The G-buffer's normal (H x W x 4: xyz, w = +1 front face, -1 back; 0 on the sky; or
    H x W x 3, taken as front faces) and view depth (H x W or H x W x 1: > 0 on a hit, 0 on the
    sky) as stored together (rgba32f, lib/gbuffer.glsl): xyz, w = the depth signed by the
    face. A back face at depth 0 keeps its sign as -0.0; normal.w reads back 0 where depth is 0."""
    normal = np.asarray(normal, np.float32)
    z = np.abs(np.asarray(depth, np.float32).reshape(normal.shape[0], normal.shape[1]))
    face = normal[..., 3] if normal.shape[-1] > 3 else np.ones(z.shape, np.float32)
    return np.concatenate([normal[..., :3], np.copysign(z, np.where(face < 0.0, -1.0, 1.0))[..., None]],
                          axis=-1).astype(np.float32)


def unpack_normal_depth(stored: np.ndarray) -> tuple:
    """(normal H x W x 4 with w = +1 / -1 / 0 on the sky, depth H x W x 1), float32, from the
    stored normal-and-depth (H x W x 4): what glsl/lib/gbuffer.glsl's accessors return."""
    stored = np.asarray(stored, np.float32)
    w = stored[..., 3:4]
    normal = np.concatenate([stored[..., :3], np.sign(w) + np.float32(0.0)], axis=-1)   # + 0: no -0.0
    return normal.astype(np.float32), np.abs(w).astype(np.float32)


def camera_plane_rays(camera: dict, width: int, height: int) -> np.ndarray:
    """H x W x 3 float32: per pixel film point (its centre plus the frame's jitter, `u_jitter`
    when the dict holds it: lib/camera.glsl film_point), forward + sx right + sy up
    (camera_plane_ray, the primary ray before it is normalised, in the same float32 steps),
    so that a point at view depth z is camera + z * ray."""
    f32 = np.float32
    jx, jy = (f32(v) for v in camera.get("u_jitter", (0.0, 0.0)))
    x = (np.arange(width, dtype=f32) + f32(0.5) + jx)[None, :]
    y = (np.arange(height, dtype=f32) + f32(0.5) + jy)[:, None]
    t, aspect = f32(camera["u_tan_half_fov"]), f32(width) / f32(height)
    sx = (f32(2.0) * x / f32(width) - f32(1.0)) * t * aspect
    sy = (f32(1.0) - f32(2.0) * y / f32(height)) * t
    fwd, right, up = (np.asarray(camera[k], f32) for k in ("u_cam_forward", "u_cam_right", "u_cam_up"))
    return (fwd + sx[..., None] * right + sy[..., None] * up).astype(f32)


def unpack_position(depth: np.ndarray, camera: dict) -> np.ndarray:
    """World positions (H x W x 4, w = 1 on a hit, 0 on the sky) from the view depth
    (H x W or H x W x 1; 0 on the sky) and this frame's camera uniforms."""
    z = np.asarray(depth, np.float32).reshape(depth.shape[0], depth.shape[1])
    rays = camera_plane_rays(camera, z.shape[1], z.shape[0])
    hit = z > 0.0
    p = np.asarray(camera["u_cam_pos"], np.float32) + z[..., None] * rays
    out = np.concatenate([p, np.ones_like(z)[..., None]], axis=-1)
    out[~hit] = 0.0
    return out.astype(np.float32)


def material_indices(object_id: np.ndarray, objects: np.ndarray) -> np.ndarray:
    """H x W material index of each pixel's object (the packed scene's objects[].info.y); -1 on the sky."""
    oid = np.asarray(object_id).reshape(object_id.shape[0], object_id.shape[1])
    idx = objects["info"][np.where(oid >= 0, oid, 0).astype(np.int64), 1]
    return np.where(oid >= 0, idx, -1)


def unpack_surface(material_index: np.ndarray, materials: np.ndarray) -> tuple:
    """(albedo, material), H x W x 4 each, from the material index of each pixel (H x W, -1 on
    the sky: `material_indices`, or the G-buffer's material_id) and the packed scene's
    materials (scene/gpu.py): albedo (rgb, 1), material (roughness, metallic, specular,
    glossy flag); 0 on the sky."""
    mi = np.asarray(material_index).reshape(material_index.shape[0], material_index.shape[1])
    hit = mi >= 0
    mat = materials[np.where(hit, mi, 0).astype(np.int64)]
    albedo = np.concatenate([mat["albedo_roughness"][..., :3], np.ones(mi.shape + (1,), np.float32)], axis=-1)
    material = np.stack([mat["albedo_roughness"][..., 3], mat["emission_metallic"][..., 3],
                         mat["specular_glossy"][..., 0], mat["specular_glossy"][..., 1]], axis=-1)
    albedo[~hit], material[~hit] = 0.0, 0.0
    return albedo.astype(np.float32), material.astype(np.float32)


# ------------------------------------------- the temporal RNLM's guide with its geometry ----
# rnlm_guide (rgba32ui): two half floats a channel (glsl/lib/packed.glsl: the first in the low 16 bits),
# this frame's geometry sample (history_geometry's four halves: octahedral normal, view depth,
# object id) in x, y and the guide (rnlm_temporal_guide.glsl's four halves) in z, w: one fetch a
# tap gives rnlm_spatial both, and next frame's rnlm_temporal the previous frame's geometry.

def pack_halves(values: np.ndarray) -> np.ndarray:
    """... x 2k float values as ... x k uint32 of two halves each (the first in the low bits)."""
    h = np.ascontiguousarray(np.asarray(values, np.float32).astype(np.float16))
    return h.view(np.uint32)


def unpack_halves(packed: np.ndarray) -> np.ndarray:
    """The inverse of pack_halves: ... x k uint32 -> ... x 2k float32."""
    return np.ascontiguousarray(np.asarray(packed, np.uint32)).view(np.float16).astype(np.float32)


def unpack_guide_geometry(stored: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """rnlm_guide as stored (H x W x 4 uint32) -> (guide, geometry), H x W x 4 float32 each; the
    geometry's depth is its magnitude (its sign is the contact flag: guide_contact), the guide's
    values theirs (their signs are the shadow code: guide_shadow_code)."""
    geometry = unpack_halves(stored[..., 0:2])
    geometry[..., 2] = np.abs(geometry[..., 2])
    return unpack_halves(np.asarray(stored, np.uint32)[..., 2:4] & np.uint32(0x7FFF7FFF)), geometry


def guide_shadow_code(stored: np.ndarray) -> np.ndarray:
    """rnlm_guide as stored -> H x W float32, the pixel's shadow code (glsl/lib/shadow.glsl) in the
    guide halves' sign bits (glsl/lib/packed.glsl packed_shadow_code): bit 15 of z whether its
    light lights the pixel, bits 31 of z, 15 and 31 of w the light's index + 1."""
    t = np.asarray(stored, np.uint32)
    index = ((t[..., 2] >> 31) & 1) | (((t[..., 3] >> 15) & 1) << 1) | ((t[..., 3] >> 31) << 2)
    return np.where((t[..., 2] & 0x8000) != 0, index, -index.astype(np.int64)).astype(np.float32)


def guide_contact(stored: np.ndarray) -> np.ndarray:
    """rnlm_guide as stored -> H x W bool, its contact flag (the depth half's sign bit;
    glsl/lib/packed.glsl packed_contact)."""
    return (np.asarray(stored, np.uint32)[..., 1] & 0x8000) != 0


PACKINGS = ("octahedral_normal", "normal_depth", "guide_geometry", "halves")


def part_view(view: ViewSpec):
    """(read, write, read_previous) of a view that is a channel range of its source
    (`ViewSpec.part`), for BufferPool.set_view: a write stores its channels into the source,
    the others kept (packed as the source is stored)."""
    (source,), (first, end) = view.sources, view.part

    def read(pool):
        return pool.read(source)[..., first:end]

    def read_previous(pool):
        return pool.read(source, previous=True)[..., first:end]

    def write(pool, data):
        whole = pool.read(source)
        data = np.asarray(data, np.float32)
        if data.shape[:2] != whole.shape[:2] or data.shape[-1] > end - first:
            raise MglGiError(f"'{view.name}' is {end - first} channels of '{source}' a pixel "
                             f"(H x W x {end - first} at most), got {data.shape}")
        whole[..., first:first + data.shape[-1]] = data
        pool.write(source, whole)

    return read, write, read_previous


def read_depth_in_normal(pool: "BufferPool") -> np.ndarray:
    """The view depth (H x W x 1) the G-buffer stores in its normal's w (ViewSpec "depth")."""
    return unpack_normal_depth(pool.read_stored("normal"))[1]


def write_depth_in_normal(pool: "BufferPool", depth: np.ndarray) -> None:
    """Stores the view depth in the normal's w, keeping the face (its sign) the normal holds."""
    stored = pool._stored_now("normal", False)
    z = np.abs(np.asarray(depth, np.float32).reshape(pool.height, pool.width))
    stored[..., 3] = np.copysign(z, stored[..., 3])
    pool.write_stored("normal", stored)


def half_spec(spec: BufferSpec) -> BufferSpec:
    """The half-float version of a buffer: rgba16f, NumPy float16 (about 3 significant digits, max 65504)."""
    return replace(spec, format=spec.format.replace("32f", "16f"), half_ok=False)


class BufferPool:
    """The textures of one frame graph at one image size, addressed by buffer name.

    Every buffer of `specs` is allocated at construction (a history buffer twice: this
    frame's and the previous frame's texture); names outside the graph are an error.
    precision="half" stores the buffers marked `half_ok` (the radiance and filter buffers)
    as rgba16f; shaders learn that format from `format_defines()` (RADIANCE_FORMAT).
    The pool also records the frame each buffer was last written in (`written_frame`):
    a pass that reads last frame's contents asks it whether they are last frame's.

    `shared` ({buffer: the buffer whose texture it uses}, FrameGraph.shared_storage) lets
    transient buffers of one format share a texture; the pool then knows which buffer a
    shared texture holds (the last one written), and reading back one whose contents
    another has overwritten is an error naming the two.
    """

    def __init__(self, ctx, width: int, height: int, specs: dict[str, BufferSpec], precision: str = "full",
                 shared: dict[str, str] | None = None):
        if precision not in PRECISIONS:
            raise MglGiError(f"unknown precision '{precision}' (choose from {', '.join(PRECISIONS)})")
        self.ctx, self.width, self.height, self.precision = ctx, width, height, precision
        self._specs = dict(specs)
        self._stored = {n: half_spec(s) if precision == "half" and s.half_ok else s for n, s in self._specs.items()}
        self._holder_of = {n: n for n in self._specs}          # buffer -> the buffer owning its texture
        for n, h in (shared or {}).items():
            if n in self._specs and h != n:
                a, b = self._stored[n], self._stored[h]
                if a.format != b.format or a.history or b.history or self._holder_of[h] != h:
                    raise MglGiError(f"buffers {n} and {h} cannot share a texture ({a.format} / {b.format})")
                self._holder_of[n] = h
        self._textures: dict[str, list] = {}
        self._written: dict[str, int] = {}
        self._holds: dict[str, str] = {}                       # texture owner -> the buffer written in it last
        self._views: dict[str, tuple] = {}                     # name -> (ViewSpec, read function)
        self._view_previous: dict = {}                         # name -> its read of the previous frame
        for name in self._specs:
            if self._holder_of[name] == name:
                self._textures[name] = [self._texture(name) for _ in range(2 if self._specs[name].history else 1)]
        for name, h in self._holder_of.items():
            if h != name:
                self._textures[name] = self._textures[h]

    def _texture(self, name: str):
        spec = self.spec(name)
        tex = self.ctx.texture((self.width, self.height), spec.channels, dtype=spec.dtype)
        tex.filter = (self.ctx.NEAREST, self.ctx.NEAREST)
        tex.repeat_x = tex.repeat_y = False
        return tex

    def _known(self, name: str) -> None:
        if name not in self._specs:
            if name in self._views:
                raise MglGiError(f"'{name}' is not stored: it is computed from {', '.join(self._views[name][0].sources)} "
                                 f"(read it with read())")
            raise MglGiError(f"no buffer '{name}' in this pipeline (its passes declare: {', '.join(self.names())})")

    def set_view(self, view: ViewSpec, read, write=None, read_previous=None) -> None:
        """Makes `read()` of `view.name` return `read(self)` (an H x W x C float32 array): the
        pipeline gives each frame's function (its camera, its scene tables). `write(self, data)`,
        where given, makes `write()` of it store `data` in its sources (the depth: in the
        normal's w); without it the view cannot be written. `read_previous(self)`, where given,
        is `read(name, previous=True)` of it (a part of a history pair: history_diffuse)."""
        self._views[view.name] = (view, read, write)
        if read_previous is not None:
            self._view_previous[view.name] = read_previous

    def is_view(self, name: str) -> bool:
        return name in self._views and name not in self._specs

    def view_sources(self, name: str) -> tuple[str, ...]:
        return self._views[name][0].sources

    def stored_as_read(self, name: str) -> bool:
        """Whether the buffer's texture holds what `read` returns (no packing, not computed)."""
        return name in self._specs and self._stored[name].packing is None

    def spec(self, name: str) -> BufferSpec:
        """The buffer's format in this pool (half where precision="half" and the buffer allows it)."""
        try:
            return self._stored[name]
        except KeyError:
            self._known(name)
            raise

    def format_defines(self) -> dict:
        """The #define that tells shaders the image format of the `half_ok` buffers."""
        return {"RADIANCE_FORMAT": "rgba16f" if self.precision == "half" else "rgba32f"}

    def __getitem__(self, name: str):
        """This frame's texture of the buffer."""
        try:
            return self._textures[name][0]
        except KeyError:
            self._known(name)
            raise

    def previous(self, name: str):
        """The texture holding last frame's contents: a history buffer's other half, any
        other buffer's one texture (read before this frame's passes rewrite it)."""
        self._known(name)
        return self._textures[name][-1]

    def flip(self, name: str) -> None:
        """A history buffer's halves change roles: this frame's becomes the previous one."""
        pair = self._textures[name]
        if len(pair) != 2:
            raise MglGiError(f"buffer '{name}' is not a history buffer: it has no previous half to flip")
        pair.reverse()

    def __contains__(self, name: str) -> bool:
        return name in self._specs or name in self._views

    def names(self) -> list[str]:
        """Every buffer, stored or computed (ViewSpec), that `read` gives."""
        return list(self._specs) + [n for n in self._views if n not in self._specs]

    def mark_written(self, name: str, frame: int) -> None:
        self._written[name] = frame
        self._holds[self._holder_of[name]] = name

    def holds(self, name: str) -> bool:
        """Whether the buffer's texture holds its contents (not a buffer that shares it and was written since)."""
        self._known(name)
        return self._holds.get(self._holder_of[name], name) == name

    def shares_with(self, name: str) -> tuple[str, ...]:
        """The other buffers stored in this buffer's texture."""
        h = self._holder_of[name]
        return tuple(n for n, o in self._holder_of.items() if o == h and n != name)

    def written_frame(self, name: str) -> int | None:
        """The frame whose passes last wrote the buffer, None if none since the history was reset."""
        return self._written.get(name)

    def forget_writes(self) -> None:
        self._written.clear()
        self._holds.clear()

    def bytes_per_pixel(self, names=None) -> tuple[int, int]:
        """(bytes per pixel of these buffers on the GL side, history pairs twice, bytes per pixel
        of reading each back once as `read` returns it: float32, or uint8 for 8-bit buffers).
        `names` left as None: the whole pool; names outside it are skipped."""
        chosen = [n for n in (self._stored if names is None else set(names)) if n in self._stored]
        owners = {self._holder_of[n] for n in chosen}
        return (sum(self._stored[n].bytes_per_pixel for n in owners),
                sum(self._stored[n].readback_bytes_per_pixel for n in chosen))

    def read(self, name: str, previous: bool = False) -> np.ndarray:
        """The buffer as a NumPy array, H x W x C (row 0 at the top), float32 or uint8: a
        packed buffer unpacked, a computed one (ViewSpec) computed."""
        if self.is_view(name) and not previous:
            return self._views[name][1](self)
        if self.is_view(name) and name in self._view_previous:
            return self._view_previous[name](self)
        spec = self.spec(name)
        arr = self.read_stored(name, previous)
        if spec.packing == "octahedral_normal":
            return unpack_normal(arr)
        if spec.packing == "normal_depth":
            return unpack_normal_depth(arr)[0]
        if spec.packing == "guide_geometry":
            return unpack_guide_geometry(arr)[0]
        if spec.packing == "halves":
            return unpack_halves(arr)
        return arr.astype(np.float32) if arr.dtype == np.float16 else arr

    def read_stored(self, name: str, previous: bool = False) -> np.ndarray:
        """The buffer's texture as stored, H x W x C (packed buffers not unpacked): what the
        computed quantities stored inside another buffer (the depth in the normal) read."""
        spec = self.spec(name)
        if not previous and not self.holds(name):
            raise MglGiError(f"buffer '{name}' shares its storage with '{self._holds[self._holder_of[name]]}', "
                             f"which overwrote it this frame: keep it (Renderer(aovs=...), Pipeline(keep=...))")
        raw = (self.previous(name) if previous else self[name]).read()
        return np.frombuffer(raw, dtype=_NUMPY[spec.dtype]).reshape(self.height, self.width, spec.channels).copy()

    def write(self, name: str, data: np.ndarray, previous: bool = False) -> None:
        """Uploads an H x W x C (or H x W) array into the buffer (this frame's texture, or the
        previous one), packed as the buffer is stored (the octahedral normal: give xyz and the
        face in w; the normal stored with the depth keeps the depth it holds). A computed
        quantity (ViewSpec) is written into its sources where it can be (the depth)."""
        data = np.asarray(data)
        if data.ndim == 2:
            data = data[..., None]
        if self.is_view(name) and not previous:
            view, _, write = self._views[name]
            if write is None:
                raise MglGiError(f"'{name}' is not stored: it is computed from {', '.join(view.sources)} "
                                 f"(write those)")
            write(self, data)
            return
        spec = self.spec(name)
        if data.shape[:2] == (self.height, self.width):
            if spec.packing == "octahedral_normal":
                data = pack_normal(data)
            elif spec.packing == "normal_depth":
                data = pack_normal_depth(data, unpack_normal_depth(self._stored_now(name, previous))[1])
            elif spec.packing == "halves":               # 2 x channels values
                if data.shape[-1] != 2 * spec.channels:
                    raise MglGiError(f"buffer '{name}' holds {2 * spec.channels} half floats a pixel (two a channel), "
                                     f"got {data.shape[-1]} values a pixel")
                data = pack_halves(data)
            elif spec.packing == "guide_geometry":       # the guide; the geometry it holds is kept
                if data.shape[-1] != 4:
                    raise MglGiError(f"buffer '{name}' is written as its guide, 4 values a pixel, got {data.shape[-1]}")
                kept = self._stored_now(name, previous).astype(np.uint32)[..., 0:2]
                data = np.concatenate([kept, pack_halves(data[..., :4])], axis=-1)
        self.write_stored(name, data, previous)

    def _stored_now(self, name: str, previous: bool) -> np.ndarray:
        """What the buffer's texture holds for it (zeros where another buffer sharing it overwrote it)."""
        if previous or self.holds(name):
            return self.read_stored(name, previous)
        return np.zeros((self.height, self.width, self.spec(name).channels), np.float32)

    def write_stored(self, name: str, data: np.ndarray, previous: bool = False) -> None:
        """Uploads an array as the buffer stores it (no packing; fewer channels padded with 0)."""
        spec = self.spec(name)
        data = np.asarray(data)
        if data.ndim == 2:
            data = data[..., None]
        if data.shape[:2] != (self.height, self.width) or data.shape[2] > spec.channels:
            raise ValueError(f"buffer {name}: expected {self.height}x{self.width}x{spec.channels}, got {data.shape}")
        if data.shape[2] < spec.channels:
            pad = np.zeros((self.height, self.width, spec.channels), dtype=data.dtype)
            pad[..., :data.shape[2]] = data
            data = pad
        dtype = _NUMPY[spec.dtype]
        (self.previous(name) if previous else self[name]).write(np.ascontiguousarray(data.astype(dtype)).tobytes())
        if not previous:
            self._holds[self._holder_of[name]] = name

    def release(self):
        from .gl.dispatch import forget_framebuffers
        textures = [t for n, pair in self._textures.items() if self._holder_of[n] == n for t in pair]
        forget_framebuffers(self.ctx, textures)      # the fragment entry's cached framebuffers of them
        for t in textures:
            t.release()
        self._textures.clear()
