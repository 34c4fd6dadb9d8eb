"""The BVH builder and the NumPy ray-triangle reference (no GL): structure, depth bound, hits."""
from __future__ import annotations

import numpy as np
import pytest
import trimesh

from mgl_gi.scene.bvh import MAX_DEPTH, MAX_LEAF, build_bvh, check_bvh, intersect_bvh, intersect_watertight


def _soup(kind: str, n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    if kind == "uniform":                     # random small triangles in a unit cube
        c = rng.random((n, 1, 3))
        return (c + 0.05 * rng.normal(size=(n, 3, 3))).astype(np.float32)
    if kind == "clustered":                   # two dense clusters far apart, a few strays
        c = np.where(rng.random((n, 1, 1)) < 0.5, 0.0, 100.0) + 0.1 * rng.normal(size=(n, 1, 3))
        return (c + 0.01 * rng.normal(size=(n, 3, 3))).astype(np.float32)
    if kind == "same_centroid":               # every box centre equal: SAH finds no plane
        t = rng.normal(size=(n, 3, 3))
        return (t - t.mean(axis=1, keepdims=True)).astype(np.float32)
    if kind == "geometric":                   # sizes halving: SAH alone makes a deep, thin tree
        x = 2.0 ** -np.arange(n, dtype=np.float64)
        tri = np.zeros((n, 3, 3))
        tri[:, 1, 0] = x
        tri[:, 2, 1] = x
        tri[:, :, 2] = x[:, None]
        return tri.astype(np.float32)
    if kind == "sphere":
        m = trimesh.creation.icosphere(3)
        return m.triangles.astype(np.float32)
    raise ValueError(kind)


@pytest.mark.parametrize("case, kind, n", [
    (0, "uniform", 2000), (1, "clustered", 1500), (2, "same_centroid", 300), (3, "geometric", 120),
    (4, "sphere", 0), (5, "uniform", 1), (6, "uniform", 2), (7, "uniform", 5)])
def test_bvh_is_well_formed(case, kind, n):
    """Every triangle in exactly one leaf, boxes nest, no leaf deeper than the shader's stack."""
    tri = _soup(kind, n)
    lo, hi = tri.min(axis=1), tri.max(axis=1)
    bvh = build_bvh(lo, hi)
    check_bvh(bvh, lo, hi)
    assert bvh.depth <= MAX_DEPTH
    assert bvh.nodes["count"].max() <= MAX_LEAF


def test_depth_guard_keeps_deep_trees_within_the_limit():
    """With a small depth limit, the pathological (halving) soup must still fit: the builder
    switches to median splits where an SAH split would leave a subtree too deep."""
    tri = _soup("geometric", 200)
    lo, hi = tri.min(axis=1), tri.max(axis=1)
    assert build_bvh(lo, hi).depth > 8                 # SAH alone goes deeper than 8 here
    bvh = build_bvh(lo, hi, max_depth=8)
    check_bvh(bvh, lo, hi, max_depth=8)
    assert bvh.depth <= 8


def test_sah_beats_median_on_clustered_input():
    """The SAH tree of a clustered soup costs less (area-weighted node visits) than a balanced one."""
    tri = _soup("clustered", 1000, seed=3)
    lo, hi = tri.min(axis=1), tri.max(axis=1)

    def cost(bvh):
        d = np.maximum(bvh.nodes["bmax"] - bvh.nodes["bmin"], 0).astype(np.float64)
        area = 2 * (d[:, 0] * d[:, 1] + d[:, 1] * d[:, 2] + d[:, 2] * d[:, 0])
        leaf = bvh.nodes["count"] > 0
        return float((area[~leaf].sum() + (area[leaf] * bvh.nodes["count"][leaf]).sum()) / area[0])

    sah = build_bvh(lo, hi)
    balanced = build_bvh(lo, hi, max_depth=int(np.ceil(np.log2(1000 / 4))))   # forces median splits
    assert cost(sah) < cost(balanced)


def _rays(n, seed=0):
    rng = np.random.default_rng(seed)
    o = rng.random((n, 3)) * 2.0 - 0.5
    d = rng.normal(size=(n, 3))
    d[: n // 8, 1] = 0.0                      # some directions with exact zero components
    return o, d / np.linalg.norm(d, axis=1, keepdims=True)


@pytest.mark.parametrize("case, kind, n", [(0, "uniform", 800), (1, "sphere", 0), (2, "same_centroid", 100)])
def test_bvh_walk_finds_the_brute_force_hits(case, kind, n):
    """Walking the BVH gives exactly the brute-force closest hits (same test, float64)."""
    tri = _soup(kind, n)
    lo, hi = tri.min(axis=1), tri.max(axis=1)
    bvh = build_bvh(lo, hi)
    o, d = _rays(600, seed=case)
    t_ref, i_ref, _ = intersect_watertight(o, d, tri[:, 0], tri[:, 1], tri[:, 2])
    sorted_tri = tri[bvh.order]
    t, i = intersect_bvh(bvh, sorted_tri[:, 0], sorted_tri[:, 1], sorted_tri[:, 2], o, d)
    assert np.array_equal(np.isinf(t), np.isinf(t_ref))
    hit = np.isfinite(t)
    assert hit.sum() > 50
    assert np.array_equal(t[hit], t_ref[hit])          # the same float64 arithmetic: exact


def _moller_trumbore(o, d, v0, v1, v2):
    """Closest hit distances by Moller-Trumbore (1997): independent maths for the reference."""
    e1, e2 = v1 - v0, v2 - v0
    p = np.cross(d[:, None, :], e2[None])
    det = np.einsum("tk,rtk->rt", e1, p)
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / det
        s = o[:, None, :] - v0[None]
        u = np.einsum("rtk,rtk->rt", s, p) * inv
        q = np.cross(s, e1[None])
        v = np.einsum("rk,rtk->rt", d, q) * inv
        t = np.einsum("tk,rtk->rt", e2, q) * inv
    ok = (np.abs(det) > 1e-14) & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 0)
    return np.where(ok, t, np.inf).min(axis=1)


def test_reference_agrees_with_moller_trumbore():
    """The watertight reference against a plain Moller-Trumbore test: same distances, same points."""
    m = trimesh.creation.icosphere(2)
    tri = m.triangles
    o, d = _rays(400, seed=5)
    t, i, bary = intersect_watertight(o, d, tri[:, 0], tri[:, 1], tri[:, 2])
    t_mt = _moller_trumbore(o, d, tri[:, 0], tri[:, 1], tri[:, 2])
    assert np.count_nonzero(np.isfinite(t) != np.isfinite(t_mt)) == 0
    both = np.isfinite(t)
    assert both.sum() > 100
    np.testing.assert_allclose(t[both], t_mt[both], rtol=1e-9)             # float64 on both sides
    p = np.einsum("rk,rkj->rj", bary[both], tri[i[both]])
    np.testing.assert_allclose(p, o[both] + t[both, None] * d[both], atol=1e-9)


def test_reference_is_watertight_on_shared_edges_and_vertices():
    """Rays from inside a closed mesh aimed exactly at its vertices and edge midpoints all hit."""
    m = trimesh.creation.icosphere(2)
    v = m.vertices.astype(np.float32)
    edges = m.edges_unique
    targets = np.concatenate([v, 0.5 * (v[edges[:, 0]] + v[edges[:, 1]])])
    o = np.tile(np.float32([0.01, -0.02, 0.03]), (len(targets), 1))
    t, i, _ = intersect_watertight(o, targets - o, *(v[m.faces][:, k] for k in range(3)))
    assert np.all(np.isfinite(t)), f"{np.count_nonzero(~np.isfinite(t))} rays leaked"
