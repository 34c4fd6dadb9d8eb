"""What a rendered frame's EXR holds: the layers, the alpha, the header (docs/exr-layers.md).

`frame_exr(renderer, out)` gives the beauty, alpha, AOV layers and header attributes of the
frame a Renderer rendered last; `write_frame(path, renderer, out)` writes it by extension
(EXR with all of it, PNG the displayed sRGB image, NPY the linear beauty). The CLI's
`mgl-gi render` and `Renderer.save` both write through here, so the table in
docs/exr-layers.md is true of both.
"""
from __future__ import annotations

import os

import numpy as np

from ._version import __version__

#: The AOV layers of every EXR, in the order docs/exr-layers.md lists them: (layer, buffer).
EXR_AOVS = (("albedo", "albedo"), ("normal", "normal"), ("depth", "depth"), ("motion", "motion"),
            ("position", "position"), ("object_id", "object_id"), ("diffuse", "diffuse"),
            ("specular", "specular"), ("emission", "emission"))

#: The buffers a frame's EXR reads (render(aovs=EXR_BUFFERS) returns all of them).
EXR_BUFFERS = tuple(b for _, b in EXR_AOVS) + ("radiance",)

#: The reconstruction's two-channel buffers hold a (diffuse, specular) pair each.
PAIRED_AOVS = ("confidence", "history_length", "variance")


def _buffer(renderer, out: dict | None, name: str):
    """The buffer as render() returns it: from `out` if there, else read from the pipeline."""
    if out is not None and name in out:
        return out[name]
    buffers = renderer.pipeline.buffers
    if name not in buffers:
        return None
    arr = renderer.pipeline.read(name)
    return arr[..., :3] if arr.shape[-1] == 4 else (arr[..., 0] if arr.shape[-1] == 1 else arr)


def frame_exr(renderer, out: dict | None = None, extra_aovs=()) -> tuple[np.ndarray, np.ndarray, dict, dict]:
    """(beauty, alpha, layers, attributes) of the frame `renderer` rendered last.

    beauty: `color` (the reconstruction's output, or the raw estimate with denoise="none");
    alpha: 1 where the pixel centre's primary ray hit something, 0 on the sky; layers: the AOVs
    of EXR_AOVS the passes made, `noisy` (the raw path-traced estimate, `radiance`) when a
    filter ran, and the buffers named in `extra_aovs` (a two-channel (diffuse, specular) pair
    becomes `<name>_diffuse` and `<name>_specular`); attributes: see frame_attributes.
    """
    beauty = _buffer(renderer, out, "color")
    object_id = _buffer(renderer, out, "object_id")
    alpha = (object_id >= 0).astype(np.float32)
    layers = {}
    for layer, name in EXR_AOVS:
        v = _buffer(renderer, out, name)
        if v is not None:
            layers[layer] = v
    if renderer.settings.denoise != "none":
        noisy = _buffer(renderer, out, "radiance")
        if noisy is not None:
            layers["noisy"] = noisy
    for name in extra_aovs:
        v = _buffer(renderer, out, name)
        if v is None:
            continue
        if name in PAIRED_AOVS and v.ndim == 3 and v.shape[-1] == 2:
            layers[f"{name}_diffuse"], layers[f"{name}_specular"] = v[..., 0], v[..., 1]
        else:
            layers[name] = v
    return beauty, alpha, layers, frame_attributes(renderer)


def frame_attributes(renderer) -> dict:
    """The EXR header of the frame rendered last: `software` (mgl_gi and its version), the
    settings (`mgl_gi:spp`, `:bounces`, `:seed`, `:denoiser`, `:jitter`, `:frame`, `:scene`,
    `:gl_renderer`) and the camera as OpenEXR's standard `worldToCamera` and `worldToNDC`."""
    from .camera import exr_world_to_camera, exr_world_to_ndc
    s = renderer.settings
    scene = renderer.scene
    info = renderer.ctx.info if hasattr(renderer.ctx, "info") else {}
    attrs = {
        "software": f"mgl_gi {__version__}",
        "mgl_gi:version": __version__,
        "mgl_gi:spp": int(s.spp),
        "mgl_gi:bounces": int(s.bounces),
        "mgl_gi:seed": int(s.seed),
        "mgl_gi:denoiser": str(s.denoise),
        "mgl_gi:jitter": int(bool(s.jitter)),
        "mgl_gi:scene": str(scene.path) if scene.path else "<built in code>",
        "mgl_gi:gl_renderer": str(info.get("GL_RENDERER", "?")),
    }
    if renderer.frame is not None:
        attrs["mgl_gi:frame"] = int(renderer.frame)
    camera = renderer.camera if renderer.camera is not None else scene.camera.at(0)
    attrs["worldToCamera"] = exr_world_to_camera(camera)
    attrs["worldToNDC"] = exr_world_to_ndc(camera, s.width / s.height)
    return attrs


def write_frame(path, renderer, out: dict | None = None, half: bool = False, extra_aovs=()) -> None:
    """Writes the frame `renderer` rendered last to `path`, by extension: .exr (beauty, A, the
    AOV layers and the header of frame_exr; `half`: half-float channels, positions, depths and
    ids still float32), .png (the displayed sRGB image), .npy (the linear beauty)."""
    from . import io
    if io._ext(path) == ".png":
        display = out["display"] if out is not None and "display" in out else renderer.pipeline.read("display")[..., :3]
        io.write_png(path, display)
        return
    if io._ext(path) != ".exr":
        io.write_image(path, _buffer(renderer, out, "color"))
        return
    beauty, alpha, layers, attrs = frame_exr(renderer, out, extra_aovs)
    io.write_exr(os.fspath(path), beauty, layers, alpha=alpha, attributes=attrs, half=half)
