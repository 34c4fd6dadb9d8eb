"""Image input/output for mgl_gi: EXR (beauty + AOV layers), PNG, NPY.

Conventions (see DESIGN.md, "Image conventions"):

* Arrays are ``H x W x C``, row 0 is the top of the image.
* Float images are *linear* radiance; PNG files hold sRGB-encoded 8-bit.
* An EXR file holds the beauty as channels ``R, G, B`` and each AOV layer
  as ``<layer>.<suffix>`` channels, e.g. ``albedo.R``, ``normal.X``,
  ``depth.Z``, ``motion.X``.  The suffixes of the known layers are in
  :data:`LAYER_CHANNELS`; any other layer uses ``R,G,B`` / ``R,G,B,A`` for
  3 / 4 channels and ``Y`` for one channel.
* What a rendered frame's EXR holds (beauty, ``A``, ``noisy``, the AOVs, the header) is
  decided in ``mgl_gi/output.py`` and documented in ``docs/exr-layers.md``.
* Nothing is half-written: every writer goes through :func:`atomic_write`
  (write a temporary file in the same folder, then ``os.replace``).

Errors a user can cause (bad path, unknown extension, wrong array shape)
raise :class:`OutputError` with one line naming the path and the problem.
"""

from __future__ import annotations

import os
import secrets
from typing import Callable, Mapping

import numpy as np

from .tonemap import TONEMAP_NAMES, TONEMAPS as _TONEMAP_TABLE

__all__ = [
    "OutputError",
    "LAYER_CHANNELS",
    "SUPPORTED_READ_EXTENSIONS",
    "SUPPORTED_WRITE_EXTENSIONS",
    "TONEMAPS",
    "atomic_write",
    "srgb_encode",
    "srgb_decode",
    "apply_tonemap",
    "to_display_u8",
    "write_png",
    "write_exr",
    "read_exr",
    "read_exr_header",
    "read_image",
    "write_image",
    "format_frame_path",
    "sequence_paths",
    "check_outputs",
    "write_json",
]


try:  # the package's base class of user-facing errors (CLI: one line, exit 2)
    from .errors import MglGiError as _ErrorBase
except ImportError:  # pragma: no cover - io.py used on its own
    _ErrorBase = Exception


class OutputError(_ErrorBase):
    """A file could not be read or written; the message is one line naming
    the path and what went wrong.  A subclass of ``mgl_gi.errors.MglGiError``
    (so the CLI prints it as one line), hence of Exception."""


#: Channel suffixes of the AOV layers named in DESIGN.md (in this order).
LAYER_CHANNELS: dict[str, str] = {
    "albedo": "RGB",
    "diffuse": "RGB",
    "specular": "RGB",
    "emission": "RGB",
    "normal": "XYZ",
    "depth": "Z",
    "motion": "XY",
    "position": "XYZ",
    "object_id": "X",        # one channel, as Blender's IndexOB.X
    "noisy": "RGB",
}

#: Layers written as float32 even with ``half=True``: half floats hold integers exactly only
#: up to 2048 and positions and depths to 3 significant digits.
FULL_PRECISION_LAYERS = ("depth", "position", "object_id")

#: The largest finite half float; ``half=True`` clamps finite values to +-HALF_MAX.
HALF_MAX = 65504.0

#: Suffixes for layers not in LAYER_CHANNELS, by channel count.
_FALLBACK_CHANNELS: dict[int, str] = {1: "Y", 3: "RGB", 4: "RGBA"}

#: Order used to sort the channels of a layer read from a file when the
#: layer is not in LAYER_CHANNELS (unknown suffixes come after, by name).
_FALLBACK_READ_ORDER = "RGBAXYZWUV"

SUPPORTED_READ_EXTENSIONS = (".exr", ".png", ".jpg", ".jpeg", ".npy")
SUPPORTED_WRITE_EXTENSIONS = (".exr", ".png", ".npy")
TONEMAPS = TONEMAP_NAMES     # mgl_gi/tonemap.py


def _one_line(exc: BaseException) -> str:
    """The message of *exc* on a single line."""
    text = " ".join(str(exc).split())
    return text or type(exc).__name__


def _ext(path) -> str:
    return os.path.splitext(os.fspath(path))[1].lower()


# --------------------------------------------------------------------------
# atomic writing
# --------------------------------------------------------------------------

def atomic_write(path, write_fn: Callable[[str], object]) -> None:
    """Write *path* atomically.

    Creates the parent folder if needed, calls ``write_fn(tmp_path)`` with a
    temporary path in the same folder that keeps the real extension (for
    ``out.exr``: ``.out_<random>.tmp.exr``; libraries choose the format by
    extension), then renames it to *path* with :func:`os.replace`.  On any
    exception (including KeyboardInterrupt) the temporary file is removed
    and the exception re-raised unchanged, so no half-written file is ever
    left at *path* or beside it.  A *write_fn* that returns without creating
    the temporary file raises :class:`OutputError`.
    """
    path = os.fspath(path)
    parent = os.path.dirname(os.path.abspath(path))
    stem, ext = os.path.splitext(os.path.basename(path))
    os.makedirs(parent, exist_ok=True)
    # the stem is cut so the temporary name stays short (a 250-byte name must still work)
    stem = stem.encode()[:max(1, 200 - len(ext.encode()))].decode(errors="ignore") or "out"
    tmp = os.path.join(parent, f".{stem}_{secrets.token_hex(6)}.tmp{ext}")
    try:
        write_fn(tmp)
        if not os.path.exists(tmp):
            raise OutputError(f"{path}: the writer returned without creating a file")
        os.replace(tmp, path)
    except BaseException:
        try:
            os.remove(tmp)
        except FileNotFoundError:
            pass
        except OSError:  # pragma: no cover - best effort cleanup
            pass
        raise


def _guarded_write(path, write_fn: Callable[[str], object], what: str) -> None:
    """atomic_write, turning library/OS errors into one-line OutputErrors that name *path*
    (never the temporary file)."""
    try:
        atomic_write(path, write_fn)
    except OutputError:
        raise
    except OSError as exc:
        raise OutputError(f"{os.fspath(path)}: could not write {what}: {exc.strerror or _one_line(exc)}") from exc
    except Exception as exc:
        raise OutputError(f"{os.fspath(path)}: could not write {what}: {_one_line(exc)}") from exc


def write_json(path, doc) -> None:
    """Write *doc* as indented JSON (atomically; OutputError naming *path* on failure)."""
    import json

    text = json.dumps(doc, indent=2) + "\n"

    def _write(tmp: str) -> None:
        with open(tmp, "w") as f:
            f.write(text)

    _guarded_write(path, _write, "JSON")


# --------------------------------------------------------------------------
# colour encoding and tone mapping
# --------------------------------------------------------------------------

def _float_array(a) -> np.ndarray:
    """*a* as a float array: float32 stays float32, everything else float64."""
    a = np.asarray(a)
    if a.dtype == np.float32:
        return a
    return a.astype(np.float64)


def srgb_encode(linear) -> np.ndarray:
    """Encode linear values with the sRGB transfer curve (IEC 61966-2-1).

    The input is first clamped to [0, 1] (NaN -> 0, +Inf -> 1), so the
    result is always in [0, 1].  float32 input gives float32 output, any
    other input gives float64.
    """
    x = _float_array(linear)
    x = np.clip(np.nan_to_num(x, nan=0.0, posinf=1.0, neginf=0.0), 0.0, 1.0)
    y = np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1.0 / 2.4) - 0.055)
    # 1.055 * 1 - 0.055 rounds to 1 - 2**-53 in float64; make white exactly 1.
    return np.where(x >= 1.0, 1.0, y).astype(x.dtype, copy=False)


def srgb_decode(x) -> np.ndarray:
    """Decode sRGB-encoded values to linear (inverse of :func:`srgb_encode`).

    Float input is taken as encoded values in [0, 1] (clamped; NaN -> 0);
    ``uint8`` / ``uint16`` input is first divided by 255 / 65535.
    float32 and integer input give float32, other floats give float64.
    """
    a = np.asarray(x)
    if a.dtype == np.uint8:
        a = a.astype(np.float32) / 255.0
    elif a.dtype == np.uint16:
        a = a.astype(np.float32) / 65535.0
    else:
        a = _float_array(a)
    a = np.clip(np.nan_to_num(a, nan=0.0, posinf=1.0, neginf=0.0), 0.0, 1.0)
    return np.where(a <= 0.04045, a / 12.92,
                    np.power((a + 0.055) / 1.055, 2.4)).astype(a.dtype, copy=False)


def apply_tonemap(x, tonemap: str = "clamp") -> np.ndarray:
    """Tone map linear values (per channel) into [0, 1] with a curve of the table
    :data:`mgl_gi.tonemap.TONEMAPS` (clamp, reinhard x / (1 + x), aces: Narkowicz's fit).

    Negative values become 0 first, the result is clipped to [0, 1].  Unknown names raise
    ValueError.
    """
    entry = _TONEMAP_TABLE.get(tonemap) if isinstance(tonemap, str) else None
    if entry is None:
        raise ValueError(f"unknown tone map {tonemap!r}; expected one of {', '.join(TONEMAPS)}")
    return np.clip(entry.curve(np.maximum(_float_array(x), 0.0)), 0.0, 1.0)


def _as_rgb(a: np.ndarray, what: str = "image") -> np.ndarray:
    """H x W, H x W x 1 -> grey replicated to 3 channels; H x W x 4 -> drop alpha."""
    if a.ndim == 2:
        a = a[:, :, None]
    if a.ndim != 3 or a.shape[2] not in (1, 3, 4):
        raise ValueError(f"{what} must be H x W x 3 (or H x W, H x W x 1, H x W x 4), got shape {a.shape}")
    if a.shape[2] == 1:
        a = np.repeat(a, 3, axis=2)
    elif a.shape[2] == 4:
        a = a[:, :, :3]
    return a


def to_display_u8(color_linear, exposure: float = 0.0, tonemap: str = "clamp") -> np.ndarray:
    """Convert a linear float image to displayable 8-bit sRGB (H x W x 3 uint8).

    Steps: NaN -> 0, +Inf -> largest finite value, -Inf -> 0 (so NaN shows
    black and +Inf white); multiply by ``2**exposure``; clamp to [0, 1e6]
    (keeps every tone map finite); apply *tonemap* (see
    :func:`apply_tonemap`); sRGB-encode; round to the nearest of 0..255.
    Accepts H x W x 3, and H x W / H x W x 1 (grey) / H x W x 4 (alpha
    dropped).  This is the CPU path used for PNG output of float images.
    """
    a = np.asarray(color_linear, dtype=np.float32)
    a = _as_rgb(a, "color_linear")
    a = np.nan_to_num(a, nan=0.0, posinf=np.finfo(np.float32).max, neginf=0.0)
    with np.errstate(over="ignore", invalid="ignore"):
        a = a * np.float32(np.exp2(np.float64(exposure)))
    a = np.clip(np.nan_to_num(a, nan=0.0, posinf=1e6, neginf=0.0), 0.0, 1e6)
    mapped = apply_tonemap(a, tonemap)
    enc = srgb_encode(mapped)
    return np.clip(np.floor(enc * 255.0 + 0.5), 0, 255).astype(np.uint8)


# --------------------------------------------------------------------------
# PNG
# --------------------------------------------------------------------------

def write_png(path, rgb) -> None:
    """Write an 8-bit sRGB PNG atomically with Pillow.

    *rgb* is either ``uint8`` H x W x 3 (written as is) or a float H x W x 3
    linear image (converted by :func:`to_display_u8` with its defaults:
    exposure 0, clamp).  Raises :class:`OutputError` on a bad shape or a
    failed write.
    """
    from PIL import Image

    path = os.fspath(path)
    a = np.asarray(rgb)
    if a.dtype == np.uint8:
        if a.ndim != 3 or a.shape[2] != 3:
            raise OutputError(f"{path}: a uint8 PNG image must be H x W x 3, got shape {a.shape}")
        u8 = np.ascontiguousarray(a)
    elif np.issubdtype(a.dtype, np.floating):
        try:
            u8 = to_display_u8(a)
        except ValueError as exc:
            raise OutputError(f"{path}: {_one_line(exc)}") from exc
    else:
        raise OutputError(f"{path}: PNG input must be uint8 or float, got dtype {a.dtype}")

    def _write(tmp: str) -> None:
        Image.fromarray(u8).save(tmp, format="PNG")

    _guarded_write(path, _write, "PNG")


# --------------------------------------------------------------------------
# EXR
# --------------------------------------------------------------------------

def _layer_suffixes(path: str, name: str, arr: np.ndarray) -> tuple[str, np.ndarray]:
    """Channel suffixes for layer *name* and the array as H x W x C."""
    if arr.ndim == 2:
        arr3 = arr[:, :, None]
    elif arr.ndim == 3:
        arr3 = arr
    else:
        raise OutputError(f"{path}: layer {name!r} must be H x W or H x W x C, got shape {arr.shape}")
    c = arr3.shape[2]
    if name in LAYER_CHANNELS:
        suffixes = LAYER_CHANNELS[name]
        if c != len(suffixes):
            raise OutputError(
                f"{path}: layer {name!r} needs {len(suffixes)} channel(s) ({','.join(suffixes)}), "
                f"got shape {arr.shape}")
    else:
        if c not in _FALLBACK_CHANNELS:
            raise OutputError(
                f"{path}: layer {name!r} has {c} channels; a layer not in LAYER_CHANNELS "
                f"must have 1, 3 or 4 channels (got shape {arr.shape})")
        suffixes = _FALLBACK_CHANNELS[c]
    return suffixes, arr3


def _attribute(path: str, name: str, value):
    """An EXR header value OpenEXR's binding writes: str, int, float, a 4x4 float32 matrix (m44f)."""
    if not isinstance(name, str) or not name:
        raise OutputError(f"{path}: bad header attribute name {name!r}")
    if isinstance(value, bool):
        return int(value)
    if isinstance(value, (str, int, float)):
        return value
    if isinstance(value, np.generic):
        return value.item()
    a = np.asarray(value)
    if a.shape == (4, 4) and np.issubdtype(a.dtype, np.floating):
        return np.ascontiguousarray(a, dtype=np.float32)
    raise OutputError(f"{path}: header attribute {name!r}: expected a string, a number or a 4x4 matrix, "
                      f"found {type(value).__name__}")


def _store(a: np.ndarray, half: bool) -> np.ndarray:
    if not half:
        return np.ascontiguousarray(a, dtype=np.float32)
    with np.errstate(invalid="ignore"):
        clamped = np.where(np.isfinite(a), np.clip(a, -HALF_MAX, HALF_MAX), a)
    return np.ascontiguousarray(clamped, dtype=np.float16)


def write_exr(path, beauty, layers: Mapping[str, np.ndarray] | None = None, *, alpha=None,
              attributes: Mapping[str, object] | None = None, half: bool = False) -> None:
    """Write a single-part scanline EXR atomically: float32 pixels (or half), ZIP compression.

    *beauty* (H x W x 3) becomes channels ``R, G, B`` and *alpha* (H x W), if given, ``A``.
    Each entry of *layers* maps a layer name to an H x W (one channel) or H x W x C array
    written as ``<name>.<suffix>`` channels: suffixes from :data:`LAYER_CHANNELS`
    (``albedo.R/G/B``, ``normal.X/Y/Z``, ``depth.Z``, ``motion.X/Y``, ...), otherwise
    ``.R/.G/.B`` (3 channels), ``.R/.G/.B/.A`` (4) or ``.Y`` (1).  *attributes* are extra
    header attributes: strings, ints, floats and 4x4 matrices (written as m44f, e.g. the
    standard ``worldToCamera``).  ``half=True`` stores the channels as half floats (finite
    values clamped to +-65504), except the layers of :data:`FULL_PRECISION_LAYERS`.  A layer
    whose channel count does not match its suffixes (e.g. a 2-D array for ``normal``), a size
    that differs from the beauty, a bad name or attribute raises :class:`OutputError`.
    Values are stored as given (non-finite values included).
    """
    import OpenEXR

    path = os.fspath(path)
    b = np.asarray(beauty)
    if b.ndim != 3 or b.shape[2] != 3:
        raise OutputError(f"{path}: the beauty image must be H x W x 3, got shape {b.shape}")
    h, w = b.shape[:2]
    if h == 0 or w == 0:
        raise OutputError(f"{path}: the beauty image is empty (shape {b.shape})")
    channels: dict[str, np.ndarray] = {}
    for i, s in enumerate("RGB"):
        channels[s] = _store(b[:, :, i], half)
    if alpha is not None:
        a = np.asarray(alpha)
        if a.shape != (h, w):
            raise OutputError(f"{path}: alpha must be H x W ({h} x {w}), got shape {a.shape}")
        channels["A"] = _store(a, half)
    for name, arr in (layers or {}).items():
        if not isinstance(name, str) or not name or "." in name or name == "beauty":
            raise OutputError(
                f"{path}: bad layer name {name!r} (non-empty, no '.', not 'beauty')")
        a = np.asarray(arr)
        suffixes, a3 = _layer_suffixes(path, name, a)
        if a3.shape[:2] != (h, w):
            raise OutputError(
                f"{path}: layer {name!r} is {a3.shape[1]}x{a3.shape[0]} but the beauty is {w}x{h}")
        for i, s in enumerate(suffixes):
            channels[f"{name}.{s}"] = _store(a3[:, :, i], half and name not in FULL_PRECISION_LAYERS)

    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    for name, value in (attributes or {}).items():
        if name in header or name in ("channels", "dataWindow", "displayWindow"):
            raise OutputError(f"{path}: header attribute {name!r} is set by write_exr")
        header[name] = _attribute(path, name, value)

    def _write(tmp: str) -> None:
        # OpenEXR.File(header, channels) replaces the dict's values by Channel
        # objects, so hand it a copy.
        OpenEXR.File(header, dict(channels)).write(tmp)

    _guarded_write(path, _write, "EXR")


def read_exr_header(path) -> dict:
    """The header attributes of an EXR file (OpenEXR's binding's types: m44f as 4x4 float32
    arrays); OutputError for a missing or unreadable file."""
    import OpenEXR

    path = os.fspath(path)
    if not os.path.isfile(path):
        raise OutputError(f"{path}: no such file")
    try:
        try:
            return dict(OpenEXR.File(path, header_only=True).header())
        except Exception:            # openexr 3.3.0-3.3.? fail header_only reads ("file has 0 parts")
            return dict(OpenEXR.File(path).header())
    except Exception as exc:
        raise OutputError(f"{path}: could not read EXR: {_one_line(exc)}") from exc


def _suffix_order(layer: str, suffixes: list[str]) -> list[str]:
    known = LAYER_CHANNELS.get(layer)
    if known is not None and sorted(suffixes) == sorted(known):
        return list(known)

    def key(s: str):
        i = _FALLBACK_READ_ORDER.find(s) if len(s) == 1 else -1
        return (0, i, s) if i >= 0 else (1, 0, s)

    return sorted(suffixes, key=key)


def read_exr(path) -> dict[str, np.ndarray]:
    """Read an EXR file written by :func:`write_exr` (or any single-part EXR).

    Returns ``{"beauty": H x W x 3, "<layer>": H x W x C or H x W, ...}``
    as float32 arrays.  Channels ``R, G, B`` form the beauty; channels
    ``<layer>.<suffix>`` are grouped by layer in the order of
    :data:`LAYER_CHANNELS` (``normal`` -> X, Y, Z) or, for other layers,
    R, G, B, A, X, Y, Z, W, U, V then by name; a layer of one channel is
    returned 2-D.  Other channels without a dot (e.g. ``A``) are returned
    under their own name.  A file without R, G, B has no ``"beauty"`` key.
    Missing or unreadable files raise :class:`OutputError`.
    """
    import OpenEXR

    path = os.fspath(path)
    if not os.path.isfile(path):
        raise OutputError(f"{path}: no such file")
    try:
        # separate_channels=True: one 2-D array per channel name.  The default
        # (False) silently merges "R,G,B" into "RGB" and "albedo.R/G/B" into
        # "albedo" but leaves "normal.X/Y/Z" apart.
        f = OpenEXR.File(path, separate_channels=True)
        chans = {name: np.asarray(ch.pixels) for name, ch in f.channels().items()}
    except Exception as exc:
        raise OutputError(f"{path}: could not read EXR: {_one_line(exc)}") from exc

    out: dict[str, np.ndarray] = {}
    groups: dict[str, dict[str, np.ndarray]] = {}
    top: dict[str, np.ndarray] = {}
    for name, px in chans.items():
        px = px.astype(np.float32, copy=False)
        if "." in name:
            layer, suffix = name.rsplit(".", 1)
            groups.setdefault(layer, {})[suffix] = px
        else:
            top[name] = px
    if all(c in top for c in "RGB"):
        out["beauty"] = np.stack([top.pop(c) for c in "RGB"], axis=-1)
    for name, px in top.items():
        out[name] = px
    for layer, sub in groups.items():
        order = _suffix_order(layer, list(sub))
        out[layer] = sub[order[0]] if len(order) == 1 else np.stack([sub[s] for s in order], axis=-1)
    return out


# --------------------------------------------------------------------------
# generic read / write
# --------------------------------------------------------------------------

def read_image(path, layer: str | None = None) -> np.ndarray:
    """Read an image as a float32 *linear* array (H x W x 3, or H x W x C).

    ``.exr``: the beauty (``R, G, B``), or the layer *layer* (e.g. ``noisy``, ``albedo``, or
    Blender's ``ViewLayer.Combined``: its ``<layer>.R/G/B[/A]`` channels).  ``.png`` /
    ``.jpg`` / ``.jpeg``: 8-bit sRGB converted to RGB (alpha dropped, grey replicated) and
    decoded to linear; 16-bit grey PNGs are decoded from 0..65535.  ``.npy``: ``np.load`` as
    float32, unchanged.  An unknown extension, a missing file, an unreadable file or a layer
    the file does not hold (the message lists those it has) raises :class:`OutputError`.
    """
    path = os.fspath(path)
    ext = _ext(path)
    if ext not in SUPPORTED_READ_EXTENSIONS:
        raise OutputError(
            f"{path}: unsupported image extension {ext or '(none)'!r}; "
            f"supported: {', '.join(SUPPORTED_READ_EXTENSIONS)}")
    if not os.path.isfile(path):
        raise OutputError(f"{path}: no such file")
    if layer is not None and ext != ".exr":
        raise OutputError(f"{path}: only EXR files have layers (asked for layer {layer!r})")
    if ext == ".exr":
        data = read_exr(path)
        if layer is not None:
            if layer not in data or layer == "beauty":
                names = sorted(k for k in data if k != "beauty")
                raise OutputError(f"{path}: no layer {layer!r} (layers: {', '.join(names) or 'none'}"
                                  f"{'; R,G,B is the beauty, read without a layer' if 'beauty' in data else ''})")
            return data[layer]
        if "beauty" not in data:
            raise OutputError(f"{path}: EXR has no R,G,B channels (has {', '.join(sorted(data))}); "
                              f"name a layer")
        return data["beauty"]
    if ext == ".npy":
        try:
            return np.load(path, allow_pickle=False).astype(np.float32)
        except Exception as exc:
            raise OutputError(f"{path}: could not read NPY: {_one_line(exc)}") from exc
    from PIL import Image

    try:
        with Image.open(path) as img:
            if img.mode in ("I;16", "I;16B", "I;16L"):
                a = np.asarray(img, dtype=np.uint16)
                a = np.repeat(a[:, :, None], 3, axis=2)
            else:
                a = np.asarray(img.convert("RGB"), dtype=np.uint8)
    except Exception as exc:
        raise OutputError(f"{path}: could not read image: {_one_line(exc)}") from exc
    return srgb_decode(a).astype(np.float32, copy=False)


def write_image(path, rgb, layers: Mapping[str, np.ndarray] | None = None,
                exposure: float = 0.0, tonemap: str = "clamp") -> None:
    """Write *rgb* (linear H x W x 3) to *path*, choosing the format by extension.

    ``.exr``: beauty + *layers*, linear float32 (exposure and tone map are
    not applied).  ``.png``: exposure, *tonemap* and sRGB applied by
    :func:`to_display_u8` (a uint8 image is written as is); layers ignored.
    ``.npy``: the raw float32 beauty; layers ignored.  An unknown extension
    raises :class:`OutputError` listing the supported ones.  All writes are
    atomic.
    """
    path = os.fspath(path)
    ext = _ext(path)
    if ext == ".exr":
        write_exr(path, rgb, layers)
    elif ext == ".png":
        a = np.asarray(rgb)
        if a.dtype != np.uint8:
            if tonemap not in TONEMAPS:
                raise OutputError(
                    f"{path}: unknown tone map {tonemap!r}; expected one of {', '.join(TONEMAPS)}")
            try:
                a = to_display_u8(a, exposure=exposure, tonemap=tonemap)
            except ValueError as exc:
                raise OutputError(f"{path}: {_one_line(exc)}") from exc
        write_png(path, a)
    elif ext == ".npy":
        a = np.asarray(rgb, dtype=np.float32)

        def _write(tmp: str) -> None:
            with open(tmp, "wb") as fh:
                np.save(fh, a, allow_pickle=False)

        _guarded_write(path, _write, "NPY")
    else:
        raise OutputError(
            f"{path}: unsupported output extension {ext or '(none)'!r}; "
            f"supported: {', '.join(SUPPORTED_WRITE_EXTENSIONS)}")


def _frame_field(template: str) -> bool:
    """Whether *template* numbers frames with a ``{frame...}`` field; OutputError (naming the
    field) for any other field or a malformed brace."""
    import string

    hint = "use {frame}, e.g. out_{frame:04d}.exr; write {{ and }} for a literal brace"
    has_frame = False
    try:
        for _literal, field, _spec, _conversion in string.Formatter().parse(template):
            if field is None:
                continue
            if field != "frame":
                raise OutputError(f"{template}: unknown field {{{field}}} in the output path ({hint})")
            has_frame = True
        template.format(frame=0)
    except OutputError:
        raise
    except (KeyError, IndexError, ValueError, AttributeError, TypeError) as exc:
        raise OutputError(
            f"{template}: bad frame path template ({type(exc).__name__}: {_one_line(exc)}); {hint}") from exc
    return has_frame


def format_frame_path(template: str, frame: int) -> str:
    """Expand ``{frame}`` in an output path template with Python format syntax.

    ``format_frame_path("out_{frame:04d}.exr", 7) == "out_0007.exr"``.
    The path is a template: ``{{`` and ``}}`` stand for literal braces, and a
    field other than ``{frame...}`` (``{x}``, ``{frame.real}``, ``{}``) or a
    bad format spec raises :class:`OutputError` naming the template and the field.
    """
    template = os.fspath(template)
    _frame_field(template)
    return template.format(frame=frame)


#: The suffix added to an output path without {frame} when several frames are rendered.
AUTO_FRAME_SUFFIX = "_{frame:04d}"


def sequence_paths(template: str, frames) -> list[str]:
    """The file each frame is written to: *frames* is a count (frames 0..frames-1) or the
    frame numbers themselves (a range such as ``range(40, 60)``).

    A template with ``{frame...}`` is expanded with each frame's number; without one, a
    single frame goes to the path itself and several frames get the automatic suffix
    before the extension (``seq.png`` -> ``seq_0040.png``, ``seq_0041.png``, ...).
    Two frames that would land in one file raise :class:`OutputError`.
    """
    template = os.fspath(template)
    numbers = list(range(frames)) if isinstance(frames, int) else list(frames)
    if not _frame_field(template) and len(numbers) > 1:
        stem, ext = os.path.splitext(template)
        template = stem + AUTO_FRAME_SUFFIX + ext
    paths = [template.format(frame=f) for f in numbers]
    seen: dict[str, int] = {}
    for f, p in zip(numbers, paths):
        if p in seen:
            raise OutputError(f"{template}: frames {seen[p]} and {f} would both be written to {p} "
                              "(the template must give each frame its own name)")
        seen[p] = f
    return paths


# --------------------------------------------------------------------------
# checking where a command will write, before it works
# --------------------------------------------------------------------------

def _identity(path: str):
    """(device, inode) of an existing file, else None."""
    try:
        st = os.stat(path)
    except OSError:
        return None
    return (st.st_dev, st.st_ino)


def _name_max(folder: str) -> int:
    try:
        return int(os.pathconf(folder, "PC_NAME_MAX"))
    except (OSError, ValueError, AttributeError):
        return 255


def _nearest_existing(folder: str) -> str:
    while folder and not os.path.lexists(folder):
        up = os.path.dirname(folder)
        if up == folder:
            break
        folder = up
    return folder or os.curdir


def check_outputs(outputs, inputs=()) -> None:
    """Checks every file a command will write before it does any work.

    *outputs* holds ``(option, path, extensions)`` triples (``("--stats", "s.json",
    (".json",))``; a sequence repeats the option once per frame), *inputs* ``(what, path)``
    pairs of files the command reads (the scene file, its meshes). Raises
    :class:`OutputError`, one line naming the option and the path as given, when a path

    * does not end in one of its *extensions*,
    * is a folder, or ends in a separator,
    * is the same file as an input (nothing the user owns is overwritten) or another output,
    * has a name longer than the file system allows,
    * lies where no file can be made: under a file, or in a folder that refuses a new file
      (checked by creating and removing an empty hidden file in the nearest existing folder).
    """
    taken: dict = {}
    for what, path in inputs:
        path = os.fspath(path)
        taken[os.path.realpath(path)] = what
        ident = _identity(path)
        if ident is not None:
            taken[ident] = what
    real_parents: dict[str, str] = {}
    probed: dict[str, str | None] = {}
    name_max: dict[str, int] = {}
    for option, path, extensions in outputs:
        path = os.fspath(path)
        where = f"{option} {path}"
        if not path or path.endswith((os.sep, "/")) or os.path.isdir(path):
            raise OutputError(f"{where}: is a folder; give a file name")
        ext = _ext(path)
        if extensions and ext not in extensions:
            raise OutputError(f"{where}: must end in {' or '.join(extensions)} (found {ext or 'no extension'!r})")
        parent = os.path.dirname(os.path.abspath(path))
        if parent not in real_parents:
            real_parents[parent] = os.path.realpath(parent)
        real = os.path.join(real_parents[parent], os.path.basename(path))
        ident = _identity(path)
        for key in (real, ident):
            if key is not None and key in taken:
                other = taken[key]
                raise OutputError(f"{where}: is also {other}; refusing to overwrite it"
                                  if not other.startswith("-") else f"{where}: is also the {other} file")
        taken[real] = option
        if ident is not None:
            taken[ident] = option
        if parent not in probed:
            probed[parent] = _folder_problem(parent)
            name_max[parent] = _name_max(_nearest_existing(parent))
        limit = name_max[parent]
        for part in os.path.abspath(path).split(os.sep):
            if len(part.encode()) > limit:
                raise OutputError(f"{where}: a name of {len(part.encode())} bytes, longer than the file system "
                                  f"allows ({limit})")
        if probed[parent] is not None:
            raise OutputError(f"{where}: {probed[parent]}")


def _folder_problem(folder: str) -> str | None:
    """Why no file can be created in *folder* (made if missing), or None."""
    existing = _nearest_existing(folder)
    if not os.path.isdir(existing):
        return f"{existing} is a file, not a folder"
    import tempfile
    try:
        fd, probe = tempfile.mkstemp(prefix=".mgl_gi_probe_", dir=existing)
    except OSError as exc:
        return f"cannot write in {existing} ({exc.strerror or _one_line(exc)})"
    os.close(fd)
    try:
        os.remove(probe)
    except OSError:  # pragma: no cover - best effort
        pass
    return None
