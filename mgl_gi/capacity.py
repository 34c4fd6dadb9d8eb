"""Will a render of this size work here? Checked before anything is allocated.

Two questions, each answered with one line when the answer is no:

* the GL driver's image limits (GL_MAX_TEXTURE_SIZE, GL_MAX_FRAMEBUFFER_WIDTH/HEIGHT,
  GL_MAX_VIEWPORT_DIMS, GL_MAX_RENDERBUFFER_SIZE): every buffer is a texture of the
  image's size and the fragment entry draws into a framebuffer of that size;
* memory: the bytes of the buffers the selected passes declare (`Pipeline.memory_needed`)
  against what the driver reports free on a GPU (when it says: NVX/ATI memory info) and,
  for reading them back into NumPy arrays, what the machine has free. A software
  renderer (llvmpipe) keeps its textures in the machine's memory, so there both count
  against the machine.
"""
from __future__ import annotations

import os

from .errors import MglGiError

_SIZE_KEYS = (("GL_MAX_TEXTURE_SIZE", 0), ("GL_MAX_TEXTURE_SIZE", 1),
              ("GL_MAX_FRAMEBUFFER_WIDTH", 0), ("GL_MAX_FRAMEBUFFER_HEIGHT", 1),
              ("GL_MAX_VIEWPORT_DIMS", 0), ("GL_MAX_VIEWPORT_DIMS", 1),
              ("GL_MAX_RENDERBUFFER_SIZE", 0), ("GL_MAX_RENDERBUFFER_SIZE", 1))


class CapacityError(MglGiError):
    """The image is larger than the GL driver allows, or its buffers do not fit in memory."""


def gl_image_limit(info: dict) -> tuple[int, int, list[str]]:
    """(largest width, largest height, the GL limits that set them) from a context's `info`."""
    best = [None, None]
    names: list[list[str]] = [[], []]
    for key, axis in _SIZE_KEYS:
        v = info.get(key)
        if v is None:
            continue
        v = int(v[axis] if isinstance(v, (tuple, list)) else v)
        if best[axis] is None or v < best[axis]:
            best[axis], names[axis] = v, [key]
        elif v == best[axis] and key not in names[axis]:
            names[axis].append(key)
    big = 1 << 30
    return (best[0] or big, best[1] or big, names[0] + [n for n in names[1] if n not in names[0]])


def check_image_size(width: int, height: int, info: dict) -> None:
    """Raises CapacityError (one line) when the GL driver cannot hold a width x height image."""
    max_w, max_h, keys = gl_image_limit(info)
    if width > max_w or height > max_h:
        raise CapacityError(f"{width}x{height} is larger than this GL driver allows ({max_w}x{max_h}: "
                            f"{', '.join(keys)} of {info.get('GL_RENDERER', 'the driver')}): "
                            f"render at most {max_w}x{max_h}")


def host_memory_available() -> int | None:
    """Bytes this process may still allocate: MemAvailable, lowered by a cgroup's limit; None if unknown."""
    found = []
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    found.append(int(line.split()[1]) * 1024)
                    break
    except (OSError, ValueError, IndexError):
        pass
    for limit_file, usage_file in (("/sys/fs/cgroup/memory.max", "/sys/fs/cgroup/memory.current"),
                                   ("/sys/fs/cgroup/memory/memory.limit_in_bytes",
                                    "/sys/fs/cgroup/memory/memory.usage_in_bytes")):
        try:
            with open(limit_file) as f:
                text = f.read().strip()
            if text == "max":
                continue
            with open(usage_file) as f:
                used = int(f.read().strip())
            limit = int(text)
            if limit < (1 << 60):                  # "no limit" is a huge number in cgroup v1
                found.append(max(0, limit - used))
        except (OSError, ValueError):
            continue
    if not found:
        try:
            found.append(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
        except (ValueError, OSError, AttributeError):
            return None
    return min(found)


def format_bytes(n: float) -> str:
    """1536 -> '1.5 KiB'."""
    for unit in ("B", "KiB", "MiB", "GiB", "TiB"):
        if abs(n) < 1024 or unit == "TiB":
            return f"{n:.0f} B" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1024.0
    raise AssertionError("unreachable")


def check_memory(width: int, height: int, device_bytes: int, host_bytes: int, software: bool,
                 device_free: int | None, host_free: int | None, what: str = "") -> None:
    """Raises CapacityError (one line) when the buffers (`device_bytes`) and their readback
    (`host_bytes`) cannot fit: on a software renderer both in the machine's memory, on a GPU
    the buffers in what the driver reports free (when it reports it) and the readback in the
    machine's. `what` describes the buffers ("22 buffers, 372 bytes a pixel")."""
    size, advice = f"{width}x{height}", "render a smaller image"
    what = f"{what}: " if what else ""
    if software:
        need = device_bytes + host_bytes
        if host_free is not None and need > host_free:
            raise CapacityError(f"{size} needs about {format_bytes(need)} ({what}{format_bytes(device_bytes)} of "
                                f"image buffers on the software renderer and {format_bytes(host_bytes)} to read "
                                f"them back), this machine has {format_bytes(host_free)} free: {advice}")
        return
    if device_free is not None and device_bytes > device_free:
        raise CapacityError(f"{size} needs about {format_bytes(device_bytes)} of GPU memory for its image buffers "
                            f"({what.rstrip(': ') or 'estimated'}), the GL driver reports {format_bytes(device_free)} "
                            f"free: {advice}")
    if host_free is not None and host_bytes > host_free:
        raise CapacityError(f"{size} needs about {format_bytes(host_bytes)} to read its buffers back, this machine "
                            f"has {format_bytes(host_free)} free: {advice}")
