"""Ray/shape intersection, vectorized over rays (float64).

Closed form for spheres, boxes (rotated about +Y), planes and quads; sphere tracing
for the SDF shapes (torus, mandelbulb). Each `hit_*` takes ray origins ro (N, 3),
unit directions rd (N, 3) and per-ray upper bounds tmax (N,) and returns
(hit (N,) bool, t (N,), n (N, 3)) with hit only for 0 < t < tmax.

Conventions shared with glsl/lib/intersect.glsl and glsl/lib/sdf.glsl:
- Normals are outward (spheres, boxes, SDFs, also when hit from inside); planes keep
  their stated unit normal, quads normalize(edge1 x edge2).
- Sphere: the near root, else the far one (the ray starts inside).
- Box: slabs in the box frame (rotate_y by -angle); the face is the slab whose t
  equals t_near (x before y before z on ties), t_far from inside.
- Plane: no hit when |n.d| < 1e-12. Quad: barycentric alpha, beta in [0, 1] inclusive.
- Closest hit keeps the first object on equal t (strict t < best); any-hit (shadow
  rays) is "some object hits before tmax".
- Sphere tracing runs inside the shape's bounding sphere (torus: major + minor;
  mandelbulb: 1.25 scale), at most `max_steps` steps; a hit when
  |d| < 0.25 scene_eps + rel_eps t; the step is max(d, 0.5 eps). The normal is the
  tetrahedral central difference of the SDF with h = max(eps, 1e-5 a) (a: torus
  major radius, mandelbulb scale).
- Mandelbulb: the power-N distance estimate with the bulb axis along +Y
  (c = p.xzy), bailout radius 2, DE = 0.5 log(r) r / dr, evaluated at
  (p - centre) / scale and multiplied by scale.
"""
from __future__ import annotations

import numpy as np

from .brdf import dot, normalize


def rotate_y(v: np.ndarray, angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.stack([c * v[:, 0] + s * v[:, 2], v[:, 1], -s * v[:, 0] + c * v[:, 2]], axis=1)


def _miss(n):
    return np.zeros(n, bool), np.full(n, np.inf), np.tile([0.0, 1.0, 0.0], (n, 1))


def hit_sphere(ro, rd, prm, tmax):
    c, r = prm["center"], prm["radius"]
    oc = ro - c
    b = dot(oc, rd)
    cc = dot(oc, oc) - r * r
    h = b * b - cc
    ok = h >= 0.0
    sq = np.sqrt(np.where(ok, h, 0.0))
    t = -b - sq
    t = np.where(t <= 0.0, -b + sq, t)
    hit = ok & (t > 0.0) & (t < tmax)
    n = (ro + t[:, None] * rd - c) / r
    return hit, t, n


def hit_box(ro, rd, prm, tmax):
    o = rotate_y(ro - prm["center"], -prm["angle"])
    d = rotate_y(rd, -prm["angle"])
    half = prm["half"]
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / d
        t1 = (-half - o) * inv
        t2 = (half - o) * inv
    tn, tf = np.minimum(t1, t2), np.maximum(t1, t2)
    t_near = np.max(tn, axis=1)
    t_far = np.min(tf, axis=1)
    hit = ~(t_near > t_far) & ~(t_far <= 0.0)       # NaN-tolerant like the GLSL comparisons
    inside = ~(t_near > 0.0)
    t = np.where(inside, t_far, t_near)
    hit &= t < tmax
    sgn = np.sign(d)
    # Face of the entry (or exit) slab: the first axis whose t equals the chosen one.
    ref, slabs, sign = np.where(inside, t_far, t_near), np.where(inside[:, None], tf, tn), np.where(inside[:, None], sgn, -sgn)
    eq = slabs == ref[:, None]
    axis = np.where(eq[:, 0], 0, np.where(eq[:, 1], 1, 2))
    nl = np.zeros_like(o)
    nl[np.arange(len(o)), axis] = sign[np.arange(len(o)), axis]
    return hit, t, rotate_y(nl, prm["angle"])


def _hit_plane(ro, rd, p0, pn, tmax):
    denom = rd @ pn
    ok = np.abs(denom) >= 1e-12
    t = ((p0 - ro) @ pn) / np.where(ok, denom, 1.0)
    return ok & (t > 0.0) & (t < tmax), t


def hit_plane(ro, rd, prm, tmax):
    hit, t = _hit_plane(ro, rd, prm["point"], prm["normal"], tmax)
    return hit, t, np.tile(prm["normal"], (len(ro), 1))


def hit_quad(ro, rd, prm, tmax):
    corner, e1, e2 = prm["corner"], prm["edge1"], prm["edge2"]
    nr = np.cross(e1, e2)
    n = nr / np.linalg.norm(nr)
    hit, t = _hit_plane(ro, rd, corner, n, tmax)
    w = nr / (nr @ nr)
    q = ro + t[:, None] * rd - corner
    alpha = np.cross(q, e2) @ w
    beta = np.cross(e1, q) @ w
    hit &= (alpha >= 0.0) & (alpha <= 1.0) & (beta >= 0.0) & (beta <= 1.0)
    return hit, t, np.tile(n, (len(ro), 1))


# --- signed distance shapes -------------------------------------------------------

def sdf_torus(q, major, minor):
    qx = np.sqrt(q[:, 0] ** 2 + q[:, 2] ** 2) - major
    return np.sqrt(qx * qx + q[:, 1] ** 2) - minor


def sdf_mandelbulb(p, power: float, iterations: int):
    c = p[:, [0, 2, 1]]
    z = c.copy()
    dr = np.ones(len(p))
    r = np.linalg.norm(z, axis=1)
    live = np.ones(len(p), bool)
    for _ in range(iterations):
        live &= ~(r > 2.0)
        if not live.any():
            break
        i = np.nonzero(live)[0]
        rs = np.maximum(r[i], 1e-12)
        zi = z[i]
        theta = np.arccos(np.clip(zi[:, 2] / rs, -1.0, 1.0)) * power
        phi = np.arctan2(zi[:, 1], zi[:, 0]) * power
        dr[i] = rs ** (power - 1.0) * power * dr[i] + 1.0
        zr = rs ** power
        z[i] = zr[:, None] * np.stack([np.sin(theta) * np.cos(phi), np.sin(phi) * np.sin(theta), np.cos(theta)],
                                      axis=1) + c[i]
        r[i] = np.linalg.norm(z[i], axis=1)
    rr = np.maximum(r, 1e-12)
    return 0.5 * np.log(rr) * r / dr


def sdf_value(prim, p):
    q = p - prim.params["center"]
    if prim.kind == "torus":
        return sdf_torus(q, prim.params["major"], prim.params["minor"])
    s = prim.params["scale"]
    return sdf_mandelbulb(q / s, prim.params["power"], prim.params["iterations"]) * s


def sdf_bound_radius(prim) -> float:
    if prim.kind == "torus":
        return prim.params["major"] + prim.params["minor"]
    return 1.25 * prim.params["scale"]


def sdf_size(prim) -> float:
    """The `a.w` of the packed object: the torus major radius, the mandelbulb scale."""
    return prim.params["major"] if prim.kind == "torus" else prim.params["scale"]


def sdf_normal(prim, p, h):
    k = [np.array(v, float) for v in ((1, -1, -1), (-1, -1, 1), (-1, 1, -1), (1, 1, 1))]
    g = sum(kk[None, :] * sdf_value(prim, p + kk[None, :] * h[:, None])[:, None] for kk in k)
    return normalize(g)


def march_sdf(prim, ro, rd, tmax, scene_eps: float, max_steps: int, rel_eps: float):
    N = len(ro)
    hit, t_out, n_out = _miss(N)
    oc = ro - prim.params["center"]
    radius = sdf_bound_radius(prim)
    b = dot(oc, rd)
    c = dot(oc, oc) - radius * radius
    disc = b * b - c
    cand = np.nonzero(disc >= 0.0)[0]
    if len(cand) == 0:
        return hit, t_out, n_out
    sq = np.sqrt(disc[cand])
    t = np.maximum(-b[cand] - sq, 0.0)
    t1 = np.minimum(-b[cand] + sq, tmax[cand])
    idx = cand
    ro_c, rd_c = ro[cand], rd[cand]
    for _ in range(max_steps):
        live = t < t1
        if not live.all():
            idx, t, t1, ro_c, rd_c = idx[live], t[live], t1[live], ro_c[live], rd_c[live]
        if len(idx) == 0:
            break
        p = ro_c + t[:, None] * rd_c
        d = sdf_value(prim, p)
        eps = 0.25 * scene_eps + rel_eps * t
        done = np.abs(d) < eps
        if done.any():
            j = idx[done]
            hit[j] = True
            t_out[j] = t[done]
            n_out[j] = sdf_normal(prim, p[done], np.maximum(eps[done], 1e-5 * sdf_size(prim)))
            keep = ~done
            idx, t, t1, ro_c, rd_c, d, eps = idx[keep], t[keep], t1[keep], ro_c[keep], rd_c[keep], d[keep], eps[keep]
        t = t + np.maximum(d, 0.5 * eps)
    return hit, t_out, n_out


_ANALYTIC = {"sphere": hit_sphere, "box": hit_box, "plane": hit_plane, "quad": hit_quad}


def hit_primitive(world, prim, ro, rd, tmax):
    if prim.kind in _ANALYTIC:
        return _ANALYTIC[prim.kind](ro, rd, prim.params, tmax)
    return march_sdf(prim, ro, rd, tmax, world.scene_eps, world.sdf_max_steps, world.sdf_rel_eps)


def trace(world, ro, rd, tmax=None):
    """Closest hit: t (N,), object index (N,) (-1: nothing before tmax) and the outward normal (N, 3)."""
    N = len(ro)
    best = np.full(N, 1e30) if tmax is None else np.array(tmax, dtype=np.float64, copy=True)
    obj = np.full(N, -1, dtype=np.int64)
    normal = np.tile([0.0, 1.0, 0.0], (N, 1))
    for i, prim in enumerate(world.objects):
        hit, t, n = hit_primitive(world, prim, ro, rd, best)
        best = np.where(hit, t, best)
        obj[hit] = i
        normal[hit] = n[hit]
    return best, obj, normal


def occluded(world, ro, rd, tmax):
    """Shadow rays: True where some object is hit before tmax."""
    blocked = np.zeros(len(ro), bool)
    tmax = np.asarray(tmax, dtype=np.float64)
    for prim in world.objects:
        todo = np.nonzero(~blocked)[0]
        if len(todo) == 0:
            break
        hit, _, _ = hit_primitive(world, prim, ro[todo], rd[todo], tmax[todo])
        blocked[todo[hit]] = True
    return blocked
