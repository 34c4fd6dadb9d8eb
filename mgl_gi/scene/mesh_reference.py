"""A NumPy reference for what the GPU sees of a mesh surface: which material a triangle hit
has, and its base colour with the texture looked up at the hit's UVs.

The NumPy oracle has no mesh tracer (oracle/lib/world.py); the mesh tests trace rays with the
float64 watertight test of scene/bvh.py (`intersect_watertight`) and give its hits (triangle,
barycentric weights) to `surface_at_hits`, which reimplements glsl/lib/bvh.glsl's
`mesh_hit_attributes` (material = the instance's first part + the triangle's part, or the
object's material; UVs interpolated) and glsl/lib/scene.glsl's `sample_base_color` (bilinear
between texel centres, repeating, v = 0 at the image's bottom row) on the arrays that
scene/gpu.py packs. It imports no GL code.
"""
from __future__ import annotations

import numpy as np

from .bvh import intersect_watertight
from .gpu import PackedScene, camera_basis


def texture_as_uploaded(image: np.ndarray) -> np.ndarray:
    """A texture's values as the GPU holds them (half floats), as float64."""
    return np.asarray(image, np.float16).astype(np.float64)


def sample_base_color(image: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """Bilinear lookup of H x W x 3 `image` at N x 2 `uv`, as the shader: texel centres at +0.5,
    repeating in both directions, v = 0 at the bottom row (row H-1), v = 1 at the top."""
    img = texture_as_uploaded(image)
    h, w = img.shape[:2]
    uv = np.asarray(uv, np.float64).reshape(-1, 2)
    p = np.stack([uv[:, 0] * w - 0.5, (1.0 - uv[:, 1]) * h - 0.5], axis=1)
    p = np.mod(p, [w, h])
    p = np.where(p >= [w, h], 0.0, p)            # the mod of a tiny negative number rounds to the size
    f = np.floor(p)
    t = p - f
    i0 = f.astype(np.int64)
    i1 = np.where(i0 + 1 >= [w, h], 0, i0 + 1)
    c00, c10 = img[i0[:, 1], i0[:, 0]], img[i0[:, 1], i1[:, 0]]
    c01, c11 = img[i1[:, 1], i0[:, 0]], img[i1[:, 1], i1[:, 0]]
    tx, ty = t[:, :1], t[:, 1:]
    return (c00 * (1 - tx) + c10 * tx) * (1 - ty) + (c01 * (1 - tx) + c11 * tx) * ty


def surface_at_hits(packed: PackedScene, triangle: np.ndarray, bary: np.ndarray) -> dict:
    """The surface at mesh hits (triangle indices into packed.mesh_data.triangles, -1 for none;
    barycentric weights of v0, v1, v2): material index, albedo (textured), roughness, metallic,
    specular, emission and UV per hit (NaN where there is no hit)."""
    tri = np.asarray(triangle, np.int64)
    n = len(tri)
    hit = tri >= 0
    t = packed.mesh_data.triangles[np.where(hit, tri, 0)]
    info = packed.meshes["info"][t["mesh"]]
    material = np.where(info[:, 3] >= 0, info[:, 3] + t["part"], info[:, 2])
    mats = packed.materials[material]
    albedo = mats["albedo_roughness"][:, :3].astype(np.float64)
    uv = np.zeros((n, 2))
    if packed.mesh_data.uvs is not None:
        u = packed.mesh_data.uvs[np.where(hit, tri, 0)]
        corners = np.stack([u["uv01"][:, :2], u["uv01"][:, 2:], u["uv2"][:, :2]], axis=1).astype(np.float64)
        uv = np.einsum("nk,nkc->nc", np.asarray(bary, np.float64), corners)
        layer = np.round(mats["specular_glossy"][:, 2]).astype(np.int64) - 1
        for li in np.unique(layer[hit & (layer >= 0)]):
            rows = hit & (layer == li)
            albedo[rows] *= sample_base_color(packed.textures[li], uv[rows])
    out = {"material": np.where(hit, material, -1), "albedo": albedo,
           "roughness": mats["albedo_roughness"][:, 3].astype(np.float64),
           "metallic": mats["emission_metallic"][:, 3].astype(np.float64),
           "specular": mats["specular_glossy"][:, 0].astype(np.float64),
           "glossy": mats["specular_glossy"][:, 1].astype(np.float64),
           "emission": mats["emission_metallic"][:, :3].astype(np.float64), "uv": uv}
    for k in out:
        if k != "material":
            out[k] = np.where(hit.reshape((-1,) + (1,) * (out[k].ndim - 1)), out[k], np.nan)
    return out


def primary_rays(state, width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
    """Origins and unit directions (float64, row-major pixels) of the rays through the pixel
    centres, as glsl/lib/camera.glsl's camera_ray."""
    forward, right, up, t = camera_basis(state)
    aspect = width / height
    x = (2.0 * (np.arange(width) + 0.5) / width - 1.0) * t * aspect
    y = (1.0 - 2.0 * (np.arange(height) + 0.5) / height) * t
    sx, sy = np.meshgrid(x, y)
    d = forward + sx[..., None] * right + sy[..., None] * up
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    o = np.broadcast_to(np.asarray(state.position, np.float64), d.shape)
    return o.reshape(-1, 3), d.reshape(-1, 3)


def mesh_gbuffer_reference(packed: PackedScene, state, width: int, height: int) -> dict:
    """The primary hits of a scene of meshes only (no other shapes) at frame 0: the float64
    watertight test over every triangle (brute force), then surface_at_hits. Arrays H x W (x C);
    `triangle` -1 where the sky is seen."""
    o, d = primary_rays(state, width, height)
    tris = packed.mesh_data.triangles
    offset = packed.meshes["offset"][tris["mesh"], :3].astype(np.float64)
    v0, v1, v2 = (tris[k].astype(np.float64) + offset for k in ("v0", "v1", "v2"))
    t, tri, bary = intersect_watertight(o, d, v0, v1, v2)
    surf = surface_at_hits(packed, tri, bary)
    out = {k: v.reshape((height, width) + v.shape[1:]) for k, v in surf.items()}
    out["triangle"] = tri.reshape(height, width)
    out["t"] = t.reshape(height, width)
    return out
