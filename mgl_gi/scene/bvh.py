"""Bounding volume hierarchy over triangles, built on the CPU, and a NumPy reference for ray hits.

Build: binned SAH (Wald 2007, "On fast construction of SAH-based bounding volume
hierarchies"), level by level: all nodes of one depth are binned, evaluated and
partitioned together with whole-array NumPy operations, so the Python loop runs
once per level (about 20 times for a million triangles), not once per node.

Layout (std430, read by glsl/lib/bvh.glsl; keep both in step): a node is 32 bytes,
`bmin, left_first, bmax, count`; an interior node (count 0) has its two children at
`left_first` and `left_first + 1`; a leaf holds triangles `left_first .. + count` of
the reordered triangle array. The root is node 0. No leaf is deeper than MAX_DEPTH,
so a traversal stack of MAX_DEPTH entries never overflows (the GLSL short stack).

Reference: `intersect_watertight` is the same watertight ray-triangle test as the
shader (Woop, Benthin, Wald 2013), in float64 over all triangles (brute force);
`intersect_bvh` walks a built BVH with it. Tests compare the shader with both;
scene/mesh_reference.py turns its hits into the surface the shader sees there (the
triangle's part material, its base-colour texture at the hit's UVs).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

NODE_DTYPE = np.dtype([("bmin", "<f4", 3), ("left_first", "<i4"), ("bmax", "<f4", 3), ("count", "<i4")])
assert NODE_DTYPE.itemsize == 32

MAX_DEPTH = 32        # = BVH_STACK_SIZE in glsl/lib/bvh.glsl
MAX_LEAF = 4          # SAH may stop earlier; a node with more triangles is always split
BINS = 16
TRAVERSAL_COST = 1.0  # one node visit, in units of one triangle test


@dataclass
class Bvh:
    """A flattened BVH: `nodes` (NODE_DTYPE, root 0) over the triangles `order` (input indices, leaf order)."""
    nodes: np.ndarray
    order: np.ndarray
    depth: int

    @property
    def num_leaves(self) -> int:
        return int(np.count_nonzero(self.nodes["count"]))


def _area(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Surface area of boxes; empty boxes (lo = +inf, hi = -inf) have area 0."""
    d = np.maximum(hi - lo, 0.0)
    return 2.0 * (d[..., 0] * d[..., 1] + d[..., 1] * d[..., 2] + d[..., 2] * d[..., 0])


def build_bvh(lo: np.ndarray, hi: np.ndarray, max_leaf: int = MAX_LEAF, bins: int = BINS,
              max_depth: int = MAX_DEPTH) -> Bvh:
    """Binned-SAH BVH over primitives with bounds `lo`, `hi` (N x 3, float32).

    A node becomes a leaf when it holds at most `max_leaf` primitives and SAH finds
    no cheaper split. Nodes whose SAH split would make a subtree too deep for
    `max_depth` are split at the centroid median instead (balanced, so that every
    node at depth d holds at most max_leaf * 2^(max_depth - d) primitives).
    """
    lo = np.ascontiguousarray(lo, dtype=np.float32)
    hi = np.ascontiguousarray(hi, dtype=np.float32)
    n = len(lo)
    if n == 0:
        raise ValueError("build_bvh: no primitives")
    if n > max_leaf * 2 ** max_depth:
        raise ValueError(f"build_bvh: {n} primitives do not fit a tree of depth {max_depth}")
    cen = 0.5 * (lo + hi)
    cap = [max_leaf * 2 ** (max_depth - d) for d in range(max_depth + 1)]
    nodes = np.zeros(max(1, 2 * n - 1), NODE_DTYPE)
    order = np.arange(n, dtype=np.int64)

    level = np.array([0]); start = np.array([0]); count = np.array([n])
    n_nodes, depth = 1, 0
    while len(level):
        k = len(level)
        offsets = np.cumsum(count) - count
        m = int(count.sum())
        seg = np.repeat(np.arange(k), count)
        pos = np.repeat(start - offsets, count) + np.arange(m)
        tri = order[pos]
        tlo, thi, c = lo[tri], hi[tri], cen[tri]
        bmin = np.minimum.reduceat(tlo, offsets, axis=0)
        bmax = np.maximum.reduceat(thi, offsets, axis=0)
        nodes["bmin"][level], nodes["bmax"][level] = bmin, bmax

        # Bin the centroids along each node's axis of widest centroid extent and sweep the
        # planes between bins for the lowest SAH cost. Small nodes get fewer bins.
        nb = np.where(count > 32, bins, np.where(count > 8, min(bins, 8), min(bins, 4)))
        cmin = np.minimum.reduceat(c, offsets, axis=0)
        ext = np.maximum.reduceat(c, offsets, axis=0) - cmin
        axis = np.argmax(ext, axis=1)
        rk = np.arange(k)
        ext_a, cmin_a = ext[rk, axis], cmin[rk, axis]
        # float64: nb / ext stays finite for the tiniest float32 extents.
        ext_a = ext_a.astype(np.float64)
        scale = np.where(ext_a > 0, nb / np.where(ext_a > 0, ext_a, 1.0), 0.0)
        c_a = np.take_along_axis(c, axis[seg][:, None], 1)[:, 0]
        b = np.clip((c_a - cmin_a[seg]) * scale[seg], 0, (nb - 1)[seg]).astype(np.int32)
        best_cost, best_plane, best_nl = _best_splits(seg, b, tlo, thi, count, nb)
        node_area = _area(bmin.astype(np.float64), bmax.astype(np.float64))
        with np.errstate(divide="ignore", invalid="ignore"):
            split_cost = TRAVERSAL_COST + best_cost / node_area
        valid = np.isfinite(best_cost) & (node_area > 0)
        leaf = (count <= 1) | ((count <= max_leaf) & (~valid | (split_cost >= count) | (depth >= max_depth)))
        if depth >= max_depth and np.any(~leaf):
            raise AssertionError("build_bvh: depth guard failed")   # cannot happen: see the cap invariant
        # SAH splits that would leave a child too big for the remaining depth: median instead.
        child_cap = cap[min(depth + 1, max_depth)]
        median = ~leaf & (~valid | (np.maximum(best_nl, count - best_nl) > child_cap))
        sah = ~leaf & ~median

        nodes["left_first"][level[leaf]] = start[leaf]
        nodes["count"][level[leaf]] = count[leaf]
        nl = np.where(sah, best_nl, count // 2)
        if np.any(sah):
            _partition_sah(order, tri, seg, b > best_plane[seg], sah, start, offsets, nl)
        for j in np.flatnonzero(median):
            _partition_median(order, cen, start[j], count[j])
        split = np.flatnonzero(~leaf)
        children = n_nodes + 2 * np.arange(len(split))
        nodes["left_first"][level[split]] = children
        nodes["count"][level[split]] = 0
        n_nodes += 2 * len(split)
        level = np.stack([children, children + 1], axis=1).ravel()
        start = np.stack([start[split], start[split] + nl[split]], axis=1).ravel()
        count = np.stack([nl[split], count[split] - nl[split]], axis=1).ravel()
        depth += 1 if len(level) else 0
    return Bvh(nodes[:n_nodes].copy(), order, depth)


def _best_splits(seg, b, tlo, thi, count, nb):
    """Per node: the cheapest SAH plane between its bins `b` (its cost, the plane = last bin on
    the left, the left count). Binning only the axis of widest centroid extent (Wald 2007)
    costs a third of binning all three and loses little."""
    k = len(count)
    best_cost = np.full(k, np.inf)
    best_plane = np.zeros(k, np.int64)
    best_nl = np.zeros(k, np.int64)
    for bins in np.unique(nb[count > 1]):
        nodes = np.flatnonzero((nb == bins) & (count > 1))
        if len(nodes) == k:
            rows, ls = slice(None), seg
        else:
            local = np.full(k, -1)
            local[nodes] = np.arange(len(nodes))
            ls = local[seg]
            rows = np.flatnonzero(ls >= 0)
            ls = ls[rows]
        kk = len(nodes)
        costs, n_left = _sweep(ls * bins + b[rows], tlo[rows], thi[rows], kk, int(bins))
        plane = costs.argmin(axis=1)
        best_cost[nodes] = costs[np.arange(kk), plane]
        best_plane[nodes] = plane
        best_nl[nodes] = n_left[np.arange(kk), plane]
    return best_cost, best_plane, best_nl


def _sweep(key, tlo, thi, k, bins):
    """SAH cost (k x bins-1, area-weighted counts) and left counts of each plane between bins.

    Arrays are laid out (3, bins, k) so that the prefix sweeps run over contiguous rows of k nodes.
    """
    kb = k * bins
    counts = np.bincount(key, minlength=kb).reshape(k, bins).T          # bins x k
    # key = node * bins + bin; transpose it to bin * k + node for the (bins, k) layout.
    tkey = (key % bins) * k + key // bins
    blo = np.full((3, kb), np.inf, np.float32)
    bhi = np.full((3, kb), -np.inf, np.float32)
    for d in range(3):
        np.minimum.at(blo[d], tkey, tlo[:, d])
        np.maximum.at(bhi[d], tkey, thi[:, d])
    blo = blo.reshape(3, bins, k)
    bhi = bhi.reshape(3, bins, k)
    l_area = _area3(*_prefix_bounds(blo, bhi, range(bins)))[:-1]
    r_area = _area3(*_prefix_bounds(blo, bhi, range(bins - 1, -1, -1)))[1:]
    n_l = np.cumsum(counts, axis=0)[:-1]
    n_r = n_l[-1:] + counts[-1:] - n_l
    cost = n_l * l_area.astype(np.float64) + n_r * r_area.astype(np.float64)
    cost[(n_l == 0) | (n_r == 0)] = np.inf
    return cost.T, n_l.T


def _prefix_bounds(lo, hi, bins_in_order):
    """Running union of the bin boxes in the given bin order, stored at each bin's own row.

    A loop over the (few) bins of whole contiguous rows: ufunc.accumulate along a
    non-last axis runs element by element and is many times slower.
    """
    out_lo, out_hi = np.empty_like(lo), np.empty_like(hi)
    prev = None
    for i in bins_in_order:
        if prev is None:
            out_lo[:, i], out_hi[:, i] = lo[:, i], hi[:, i]
        else:
            np.minimum(out_lo[:, prev], lo[:, i], out=out_lo[:, i])
            np.maximum(out_hi[:, prev], hi[:, i], out=out_hi[:, i])
        prev = i
    return out_lo, out_hi


def _area3(lo, hi):
    """Surface areas of boxes given as (3, ...) arrays; empty boxes have area 0."""
    d = hi - lo
    np.maximum(d, 0.0, out=d)
    return 2.0 * (d[0] * d[1] + d[1] * d[2] + d[2] * d[0])


def _partition_sah(order, tri, seg, right, sah, start, offsets, n_left):
    """Stable in-place partition of each SAH-split node's range of `order`: left side first."""
    left = ~right
    cl = np.cumsum(left) - left                       # left ones before each row, over the level
    base = cl[offsets]                                # ... before each node's first row
    i = np.arange(len(seg))
    to_left = (start - base)[seg] + cl
    to_right = (start + n_left - offsets + base)[seg] + i - cl
    new = np.where(left, to_left, to_right)
    rows = sah[seg]
    order[new[rows]] = tri[rows]


def _partition_median(order, cen, start, count):
    """Splits a node's range in half at the centroid median of its widest axis."""
    idx = order[start:start + count]
    c = cen[idx]
    axis = int(np.argmax(c.max(axis=0) - c.min(axis=0)))
    order[start:start + count] = idx[np.argsort(c[:, axis], kind="stable")]


def check_bvh(bvh: Bvh, lo: np.ndarray, hi: np.ndarray, max_depth: int = MAX_DEPTH) -> None:
    """Raises AssertionError unless the BVH is well formed: every primitive in exactly one leaf,
    every node's box containing its children's (and its leaf primitives'), no leaf below max_depth."""
    nodes = bvh.nodes
    assert sorted(bvh.order.tolist()) == list(range(len(lo))), "order is not a permutation"
    seen = np.zeros(len(lo), np.int64)
    stack = [(0, 0)]
    while stack:
        i, d = stack.pop()
        assert d <= max_depth, f"node {i} at depth {d}"
        nd = nodes[i]
        if nd["count"] > 0:
            ids = bvh.order[nd["left_first"]:nd["left_first"] + nd["count"]]
            seen[ids] += 1
            assert np.all(lo[ids] >= nd["bmin"]) and np.all(hi[ids] <= nd["bmax"]), f"leaf {i} bounds"
        else:
            for c in (nd["left_first"], nd["left_first"] + 1):
                assert np.all(nodes[c]["bmin"] >= nd["bmin"]) and np.all(nodes[c]["bmax"] <= nd["bmax"]), f"node {c}"
                stack.append((int(c), d + 1))
    assert np.all(seen == 1), "a primitive is in no leaf or in several"


# --- Reference ray queries (NumPy, float64) -------------------------------------------------

def intersect_watertight(orig, dirs, v0, v1, v2, tmax=np.inf):
    """Closest hits of rays (R x 3) against triangles (T x 3 each), brute force.

    The watertight test of Woop, Benthin and Wald (2013), as in glsl/lib/bvh.glsl: the
    ray is sheared onto +Z, edge functions U, V, W are taken in the sheared plane, and a
    point on an edge (a zero) counts as inside for either winding, so no ray passes
    between two triangles that share an edge. Returns t (inf on a miss), the triangle
    index (-1) and the barycentric weights of v0, v1, v2 (R x 3).
    """
    orig = np.asarray(orig, np.float64).reshape(-1, 3)
    dirs = np.asarray(dirs, np.float64).reshape(-1, 3)
    v0, v1, v2 = (np.asarray(v, np.float64).reshape(-1, 3) for v in (v0, v1, v2))
    r = len(orig)
    best_t = np.broadcast_to(np.asarray(tmax, np.float64), (r,)).copy()
    best_i = np.full(r, -1, np.int64)
    best_b = np.zeros((r, 3))
    kz = np.argmax(np.abs(dirs), axis=1)
    kx = (kz + 1) % 3
    ky = (kx + 1) % 3
    flip = dirs[np.arange(r), kz] < 0
    kx, ky = np.where(flip, ky, kx), np.where(flip, kx, ky)
    perms = np.stack([kx, ky, kz], axis=1)
    for perm in np.unique(perms, axis=0):          # rays with the same axis permutation together
        rays = np.flatnonzero(np.all(perms == perm, axis=1))
        o, d = orig[rays][:, perm], dirs[rays][:, perm]
        sx, sy, sz = (d[:, 0] / d[:, 2])[:, None], (d[:, 1] / d[:, 2])[:, None], (1.0 / d[:, 2])[:, None]
        chunk = max(1, 2_000_000 // max(1, len(rays)))
        for t0 in range(0, len(v0), chunk):
            a, b, c = (v[t0:t0 + chunk][:, perm][None] - o[:, None] for v in (v0, v1, v2))
            ax, ay = a[..., 0] - sx * a[..., 2], a[..., 1] - sy * a[..., 2]
            bx, by = b[..., 0] - sx * b[..., 2], b[..., 1] - sy * b[..., 2]
            cx, cy = c[..., 0] - sx * c[..., 2], c[..., 1] - sy * c[..., 2]
            u = cx * by - cy * bx
            v = ax * cy - ay * cx
            w = bx * ay - by * ax
            inside = ~(((u < 0) | (v < 0) | (w < 0)) & ((u > 0) | (v > 0) | (w > 0)))
            det = u + v + w
            inside &= det != 0
            with np.errstate(divide="ignore", invalid="ignore"):
                t = (u * a[..., 2] + v * b[..., 2] + w * c[..., 2]) * sz / det
            t = np.where(inside & (t > 0), t, np.inf)
            j = np.argmin(t, axis=1)
            rr = np.arange(len(rays))
            tj = t[rr, j]
            better = tj < best_t[rays]
            with np.errstate(divide="ignore", invalid="ignore"):
                bary = np.stack([u[rr, j], v[rr, j], w[rr, j]], axis=1) / det[rr, j][:, None]
            best_t[rays[better]] = tj[better]
            best_i[rays[better]] = j[better] + t0
            best_b[rays[better]] = bary[better]
    best_t[best_i < 0] = np.inf
    return best_t, best_i, best_b


def intersect_bvh(bvh: Bvh, v0, v1, v2, orig, dirs):
    """Closest hits found by walking the BVH (v* in the BVH's leaf order); same results as brute force."""
    orig = np.asarray(orig, np.float64); dirs = np.asarray(dirs, np.float64)
    r = len(orig)
    best_t = np.full(r, np.inf)
    best_i = np.full(r, -1, np.int64)
    with np.errstate(divide="ignore"):
        inv = 1.0 / np.where(dirs == 0, 1e-300, dirs)
    stack = [(0, np.arange(r))]
    while stack:
        i, rays = stack.pop()
        nd = bvh.nodes[i]
        with np.errstate(invalid="ignore", over="ignore"):
            t1 = (nd["bmin"].astype(np.float64) - orig[rays]) * inv[rays]
            t2 = (nd["bmax"].astype(np.float64) - orig[rays]) * inv[rays]
        tn = np.maximum(np.minimum(t1, t2).max(axis=1), 0.0)
        tf = np.minimum(np.maximum(t1, t2).min(axis=1), best_t[rays]) * (1 + 1e-9)
        rays = rays[tn <= tf]
        if not len(rays):
            continue
        if nd["count"] > 0:
            f, cnt = int(nd["left_first"]), int(nd["count"])
            t, j, _ = intersect_watertight(orig[rays], dirs[rays], v0[f:f + cnt], v1[f:f + cnt], v2[f:f + cnt])
            better = t < best_t[rays]
            best_t[rays[better]] = t[better]
            best_i[rays[better]] = j[better] + f
        else:
            stack.append((int(nd["left_first"]) + 1, rays))
            stack.append((int(nd["left_first"]), rays))
    return best_t, best_i
