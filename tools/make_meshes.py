"""Writes the mesh files that the scenes in scenes/ use, generated with trimesh (no external assets).

    python tools/make_meshes.py          # rewrites scenes/meshes/*.ply, *.glb

blob.ply: an icosphere (5120 triangles) displaced by a few low-frequency waves, with vertex
normals (smooth shading), no colour. torus.glb: a torus (2304 triangles) with vertex normals
and a glTF baseColorFactor (the scene gives it no material, so the file's colour is used).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh

OUT = Path(__file__).resolve().parent.parent / "scenes" / "meshes"


def blob() -> trimesh.Trimesh:
    m = trimesh.creation.icosphere(subdivisions=4, radius=1.0)
    v = m.vertices
    r = 1.0 + 0.12 * np.sin(3.0 * v[:, 0] + 1.0) * np.sin(2.0 * v[:, 1]) + 0.08 * np.cos(4.0 * v[:, 2] + 0.5 * v[:, 0])
    return trimesh.Trimesh(v * r[:, None], m.faces, process=False)


def torus() -> trimesh.Trimesh:
    m = trimesh.creation.torus(major_radius=1.0, minor_radius=0.35, major_sections=48, minor_sections=24)
    m.visual = trimesh.visual.TextureVisuals(
        material=trimesh.visual.material.PBRMaterial(baseColorFactor=[0.85, 0.45, 0.12, 1.0]))
    return m


def main():
    OUT.mkdir(parents=True, exist_ok=True)
    b = blob()
    b.export(OUT / "blob.ply", vertex_normal=True)          # writes nx, ny, nz (trimesh's vertex normals)
    t = torus()
    t.export(OUT / "torus.glb", include_normals=True)
    print(f"blob.ply: {len(b.faces)} triangles; torus.glb: {len(t.faces)} triangles -> {OUT}")


if __name__ == "__main__":
    main()
