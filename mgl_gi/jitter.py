"""The frame's subpixel jitter: a Halton(2, 3) point per frame (temporal antialiasing).

With `FrameSettings.frame_jitter` on, frame f's G-buffer and its 1 spp sample are taken
through the point `pixel + 0.5 + frame_jitter(f)` of every pixel instead of its centre
(the prepass's and the path tracer's camera ray, glsl/lib/camera.glsl `film_point`). The
temporal filters accumulate those samples in pixel-centred histories, so over frames each
pixel averages radiance over its whole area: a static view converges to the box-filtered
image, as a many-spp jittered reference (`jitter=True`) is. The sequence is Halton's in
bases 2 and 3 (Karis 2014; low discrepancy: any N consecutive frames cover the pixel
evenly), starting at index 1 (index 0 is the pixel's corner) and repeating every PERIOD
frames. Motion vectors stay the true screen motion of the surface (the jitter is in the
film point, not in the projection), so reprojection needs nothing else; what a pass needs
to rebuild last frame's rays is `u_prev_jitter`.
"""
from __future__ import annotations

PERIOD = 1024        # frames before the sequence repeats (2^10: a Halton(2) cycle)


def radical_inverse(index: int, base: int) -> float:
    """Van der Corput's radical inverse of `index` >= 0 in `base`: its digits mirrored behind the point."""
    result, scale = 0.0, 1.0 / base
    while index > 0:
        index, digit = divmod(index, base)
        result += digit * scale
        scale /= base
    return result


def frame_jitter(frame: int) -> tuple[float, float]:
    """The subpixel offset of `frame` in pixels, each coordinate in [-0.5, 0.5) (x right,
    y down): Halton(2, 3) at index (frame mod PERIOD) + 1, minus the pixel centre. Any
    integer frame >= 0."""
    i = frame % PERIOD + 1
    return radical_inverse(i, 2) - 0.5, radical_inverse(i, 3) - 0.5


def jitter_uniforms(frame: int, enabled: bool, previous_frame: int | None = None) -> dict:
    """`u_jitter` (this frame's offset) and `u_prev_jitter` (the previous frame's, `frame - 1`
    unless given) for the shaders; both (0, 0) when the frame jitter is off."""
    if not enabled:
        return {"u_jitter": (0.0, 0.0), "u_prev_jitter": (0.0, 0.0)}
    prev = frame - 1 if previous_frame is None else previous_frame
    return {"u_jitter": frame_jitter(frame), "u_prev_jitter": frame_jitter(prev)}
