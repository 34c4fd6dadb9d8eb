"""Next-event estimation with multiple importance sampling, vectorized (float64).

Shared protocol with glsl/lib/lights.glsl (World.lights, its order and its selection data are
described in lib/world.py). Numbers: u from the light stream (x picks the light, (y, z) the point,
w a box's face), v from the extra light stream (x: the alias coin of power selection).

- Selection, the probability pmf of the chosen light entering every light density below:
  - uniform: li = min(floor(u.x n), n - 1), the product rounded to float32 as on the GPU; 1/n.
  - power: j = min(floor(u.x n), n - 1) (float32 product); li = j if v.x < prob_j else alias_j;
    pmf_li of the power table.
  - none: no light (NEE off: BSDF sampling alone, every emitter hit weighted 1).
  - importance: w_i = importance(i, p, n) for every light, in order, a weighted reservoir of
    one: each light with w_i > 0 adds to the running sum S and, with q = w_i / S, becomes the
    choice if u < q (then u = u / q), else u = min((u - q) / (1 - q), 1 - 2^-24); none when no
    light has w_i > 0; pmf = w_chosen / total. importance: for a sun, phi cos(max(0, theta_i -
    theta_b)) (theta_i from n to its direction, theta_b its half angle), at least 0. Else (pbrt-v4's
    LightBounds::Importance) with d = p - centre, theta_u the half angle of the bounding sphere
    seen from p (pi inside it), theta_w between the cone's axis and d: theta_p = max(0,
    max(0, theta_w - theta_o) - theta_u); 0 if cos theta_p <= 0; else phi cos theta_p
    cos(max(0, theta_i - theta_u)) / max(|d|^2, r^2), theta_i between n and -d, at least 0.
- Quad light / emissive quad: the point corner + u.y edge1 + u.z edge2 (uniform in area).
- Box: the faces turned towards p (|o_a| > h_a, o = p in the box's frame) weighted
  area_a (|o_a| - h_a) / d_a^3, d_a the distance from o to the face's centre; the face: the first
  with weight > 0 whose running sum exceeds u.w W (W the sum), or the last with weight > 0; the
  point on it: coordinate a = sign(o_a) h_a, the next two axes (a+1, a+2 mod 3) (2 u.y - 1) h and
  (2 u.z - 1) h; area density (w_a / W) / area_a. Nothing when no face is turned towards p.
- Area emitters (quad, box): seen from behind (cos_l = -wi.n_l <= 0) nothing; solid-angle
  density pmf area_density d^2 / cos_l; the shadow ray runs from the offset origin to
  (1 - 1e-4) of where it meets the light's plane from there.
- Sphere: nothing from inside (d^2 <= r^2); else uniform in the cone it subtends:
  1 - cos_max = x / (1 + sqrt(1 - x)), x = r^2 / d^2, k = u.y (1 - cos_max), cos theta = 1 - k,
  sin theta = sqrt(k (2 - k)), phi = 2 pi u.z, in the Duff et al. frame around the direction to
  the centre; density pmf / (2 pi (1 - cos_max)); the shadow ray runs to (1 - 1e-4) of the near
  intersection with the sphere from the offset origin.
- Point light: intensity / (d^2 pmf), no MIS (a delta light).
- Sun: a delta sun (angle 0) gives irradiance / pmf along its direction; a disc is
  sampled uniformly in its cone, cos theta = 1 - u.y (1 - cos_max), phi = 2 pi u.z,
  in the Duff et al. frame around the sun direction, density pmf / solid angle.
  The shadow ray of a sun runs to t = 1e30.
- Nothing for n.wi <= 0, for f = 0, or when the shadow ray (from the offset
  origin) is blocked.
- Light samples of area emitters, spheres and sun discs are weighted by the power heuristic
  w = p_light^2 / (p_light^2 + p_brdf^2) against the BSDF's one-sample mixture density;
  BSDF-sampled hits on those lights get the complementary weight, p_light computed at the
  vertex the ray left (light_hit_pdf, sun discs in escaped_radiance), unless the direction
  came from a delta lobe or the camera: weight 1. Emissive objects that are not lights (planes,
  SDF shapes) are never light-sampled, so BSDF hits on them count fully.
"""
from __future__ import annotations

import numpy as np

from .brdf import Surfaces, brdf_eval, brdf_pdf, dot, local_to_world, make_basis
from .shadow import MAX_SHADOW_CODE
from .shapes import occluded, rotate_y
from .world import World, offset_ray

INF = 1e30


def power_heuristic(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    a2, b2 = a * a, b * b
    s = a2 + b2
    return np.where(s > 0.0, a2 / np.where(s > 0.0, s, 1.0), 0.0)


def pick_light(u_x: np.ndarray, num_lights: int) -> np.ndarray:
    """Uniform index, the product u.x * n rounded in float32 as in GLSL."""
    x = np.floor(u_x.astype(np.float32) * np.float32(num_lights)).astype(np.int64)
    return np.minimum(x, num_lights - 1)


# --- selection ----------------------------------------------------------------------------

def _cos_sub_clamped(cos_a, cos_b):
    """cos(max(0, a - b)) for angles in [0, pi] given by their cosines."""
    sa = np.sqrt(np.maximum(0.0, 1.0 - cos_a * cos_a))
    sb = np.sqrt(np.maximum(0.0, 1.0 - cos_b * cos_b))
    return np.where(cos_a >= cos_b, 1.0, cos_a * cos_b + sa * sb)


def importance(world: World, p: np.ndarray, n: np.ndarray) -> np.ndarray:
    """(N, L) bounds on each light's unshadowed irradiance at the points (relative)."""
    L = len(world.lights)
    out = np.zeros((len(p), L))
    for i in range(L):
        b, c, phi = world.select_bound[i], world.select_cone[i], world.select_phi[i]
        if i < world.num_suns:
            out[:, i] = np.maximum(0.0, phi * _cos_sub_clamped(n @ b[:3], b[3]))
            continue
        d = p - b[:3]
        d2 = dot(d, d)
        r2 = b[3] * b[3]
        wl = d / np.sqrt(np.maximum(d2, 1e-30))[:, None]
        cos_u = np.where(d2 > r2, np.sqrt(np.maximum(0.0, 1.0 - r2 / np.where(d2 > 0.0, d2, 1.0))), -1.0)
        cos_p = _cos_sub_clamped(_cos_sub_clamped(wl @ c[:3], c[3]), cos_u)
        cos_i = _cos_sub_clamped(-dot(n, wl), cos_u)
        w = phi * cos_p * cos_i / np.maximum(np.maximum(d2, r2), 1e-30)
        out[:, i] = np.where(cos_p > 0.0, np.maximum(w, 0.0), 0.0)
    return out


def select_light(world: World, u_x, v_x, p, n):
    """The light NEE picks at each point (-1: none) and its probability."""
    N, L = len(p), len(world.lights)
    if world.light_selection == "none":
        return np.full(N, -1), np.zeros(N)
    if world.light_selection == "uniform":
        return pick_light(u_x, L), np.full(N, 1.0 / L)
    if world.light_selection == "power":
        j = pick_light(u_x, L)
        keep = v_x.astype(np.float32) < world.select_prob[j]
        li = np.where(keep, j, world.select_alias[j])
        return li, world.select_pmf[li]
    w = importance(world, p, n)
    total = np.zeros(N)
    li = np.full(N, -1)
    w_chosen = np.zeros(N)
    u = np.array(u_x, dtype=np.float64, copy=True)
    for i in range(L):                   # a weighted reservoir of one, in light order
        pos = w[:, i] > 0.0
        total = np.where(pos, total + w[:, i], total)
        q = np.where(pos, w[:, i] / np.where(pos, total, 1.0), 0.0)
        take = pos & (u < q)
        li = np.where(take, i, li)
        w_chosen = np.where(take, w[:, i], w_chosen)
        with np.errstate(divide="ignore", invalid="ignore"):
            u = np.where(take, u / np.where(take, q, 1.0),
                         np.where(pos, np.minimum((u - q) / np.where(pos & (q < 1.0), 1.0 - q, 1.0), 0.99999994), u))
    pmf = np.where(li >= 0, w_chosen / np.where(total > 0.0, total, 1.0), 0.0)
    return li, pmf


def select_pmf(world: World, li: np.ndarray, p: np.ndarray, n: np.ndarray) -> np.ndarray:
    """The probability that NEE at (p, n) picks light li (per point)."""
    if len(li) == 0 or world.light_selection == "none":
        return np.zeros(len(li))
    if world.light_selection == "uniform":
        return np.full(len(li), 1.0 / len(world.lights))
    if world.light_selection == "power":
        return world.select_pmf[li]
    w = importance(world, p, n)
    total = w.sum(axis=1)
    return np.where(total > 0.0, w[np.arange(len(li)), li] / np.where(total > 0.0, total, 1.0), 0.0)


# --- emitters' geometry ---------------------------------------------------------------------

def sphere_cone_one_minus_cos(r2, d2):
    x = r2 / d2
    return x / (1.0 + np.sqrt(np.maximum(0.0, 1.0 - x)))


def box_face_weights(lt, p):
    """(N, 3) weights of the faces of box light lt turned towards p, and p in the box's frame."""
    o = rotate_y(p - lt.center, -lt.angle)
    h = lt.half
    w = np.zeros_like(o)
    for k in range(3):
        above = np.abs(o[:, k]) - h[k]
        d = o.copy()
        d[:, k] -= np.where(o[:, k] > 0.0, h[k], -h[k])
        d2 = dot(d, d)
        area = 4.0 * h[(k + 1) % 3] * h[(k + 2) % 3]
        with np.errstate(divide="ignore", invalid="ignore"):
            w[:, k] = np.where(above > 0.0, area * above / (d2 * np.sqrt(d2)), 0.0)
    return w, o


def light_hit_pdf(world: World, li, p, n, wi, t, n_light):
    """Solid-angle density with which NEE at (p, n) picks direction wi of a BSDF ray that met
    light li's surface at distance t (outward normal n_light); the selection included."""
    N = len(li)
    pdf = np.zeros(N)
    cos_l = -dot(wi, n_light)
    front = cos_l > 0.0
    for k in np.unique(li):
        lt = world.lights[k]
        i = np.nonzero((li == k) & front)[0]
        if len(i) == 0:
            continue
        if lt.kind == "quad":
            pdf[i] = t[i] ** 2 / (lt.area * cos_l[i])
        elif lt.kind == "sphere":
            dc = lt.center - p[i]
            d2, r2 = dot(dc, dc), lt.radius ** 2
            ok = d2 > r2
            pdf[i] = np.where(ok, 1.0 / (2.0 * np.pi * sphere_cone_one_minus_cos(r2, np.where(ok, d2, 2.0 * r2))), 0.0)
        elif lt.kind == "box":
            w, _ = box_face_weights(lt, p[i])
            nl = np.abs(rotate_y(n_light[i], -lt.angle))
            a = np.where((nl[:, 0] >= nl[:, 1]) & (nl[:, 0] >= nl[:, 2]), 0, np.where(nl[:, 1] >= nl[:, 2], 1, 2))
            total = w.sum(axis=1)
            h = lt.half
            area = 4.0 * h[(a + 1) % 3] * h[(a + 2) % 3]
            wa = w[np.arange(len(i)), a]
            pdf[i] = np.where(total > 0.0, wa / np.where(total > 0.0, total, 1.0) * t[i] ** 2 / (area * cos_l[i]), 0.0)
    has = pdf > 0.0
    if has.any():
        j = np.nonzero(has)[0]
        pdf[j] *= select_pmf(world, li[j], p[j], n[j])
    return pdf


def escaped_radiance(world: World, rd: np.ndarray, pdf_brdf: np.ndarray, p=None, n=None) -> np.ndarray:
    """Radiance along escaping rays: the sky plus sun discs, MIS-weighted where pdf_brdf > 0
    (p, n: the vertices the rays left, for the selection probability)."""
    L = np.tile(world.environment, (len(rd), 1))
    for k in range(world.num_suns):
        lt = world.lights[k]
        if lt.delta:
            continue
        inside = rd @ lt.direction >= lt.cos_max
        w = np.ones(len(rd))
        mis = inside & (pdf_brdf > 0.0)
        if mis.any():
            j = np.nonzero(mis)[0]
            p_light = select_pmf(world, np.full(len(j), k), p[j], n[j]) / lt.solid_angle
            w[j] = power_heuristic(pdf_brdf[j], p_light)
        L += np.where(inside, w, 0.0)[:, None] * lt.radiance[None, :]
    return L


def direct_light(world: World, s: Surfaces, p, n, ng, wo, p_glossy, u, v=None):
    """Direct light at shading points (N,): (L_matte, L_glossy, codes), L each (N, 3), the two
    lobes of f |n.wi| Li / pdf, MIS-weighted, and codes (N,) the delta-light visibility codes
    (glsl/lib/shadow.glsl: i + 1 where the sample was delta light i's and it reaches the point
    with a contribution, -(i + 1) where it does not, 0 for any other sample). u: (N, 4) the
    light stream's numbers, v the extra light stream's (needed for power selection)."""
    N = len(p)
    L_m, L_g = np.zeros((N, 3)), np.zeros((N, 3))
    codes = np.zeros(N)
    nl_count = len(world.lights)
    if nl_count == 0 or N == 0:
        return L_m, L_g, codes
    v = np.zeros((N, 4)) if v is None else v
    li, select = select_light(world, u[:, 0], v[:, 0], p, n)
    wi = np.tile([0.0, 1.0, 0.0], (N, 1))
    dist = np.full(N, INF)
    Li = np.zeros((N, 3))
    pdf_l = np.zeros(N)
    valid = li >= 0
    delta = np.zeros(N, bool)                   # a point light's or a delta sun's sample
    for k in np.unique(li[li >= 0]):
        lt = world.lights[k]
        i = np.nonzero(li == k)[0]
        sel = select[i]
        if lt.kind in ("quad", "box"):
            if lt.kind == "quad":
                y = lt.corner + u[i, 1:2] * lt.edge1 + u[i, 2:3] * lt.edge2
                nrm = np.tile(lt.normal, (len(i), 1))
                pdf_area = np.full(len(i), 1.0 / lt.area)
                ok = np.ones(len(i), bool)
            else:
                w, o = box_face_weights(lt, p[i])
                total = w.sum(axis=1)
                ok = total > 0.0
                acc = np.cumsum(w, axis=1)
                cand = ((u[i, 3] * total)[:, None] < acc) & (w > 0.0)
                last = 2 - np.argmax((w > 0.0)[:, ::-1], axis=1)
                a = np.where(cand.any(axis=1), np.argmax(cand, axis=1), last)
                h = lt.half
                rows = np.arange(len(i))
                side = np.where(o[rows, a] > 0.0, 1.0, -1.0)
                local = np.zeros((len(i), 3))
                axis = np.zeros((len(i), 3))
                local[rows, a] = side * h[a]
                b, c = (a + 1) % 3, (a + 2) % 3
                local[rows, b] = (2.0 * u[i, 1] - 1.0) * h[b]
                local[rows, c] = (2.0 * u[i, 2] - 1.0) * h[c]
                axis[rows, a] = side
                y = lt.center + rotate_y(local, lt.angle)
                nrm = rotate_y(axis, lt.angle)
                with np.errstate(divide="ignore", invalid="ignore"):
                    pdf_area = np.where(ok, w[rows, a] / np.where(ok, total, 1.0), 0.0) / (4.0 * h[b] * h[c])
            d = y - p[i]
            d2 = dot(d, d)
            r = np.sqrt(d2)
            wk = d / r[:, None]
            cos_l = -dot(wk, nrm)
            ok &= cos_l > 0.0
            pdf = sel * pdf_area * d2 / np.where(ok, cos_l, 1.0)
            # from the offset origin to just short of the light's plane (as the shader does:
            # measured from p, the offset could carry a shadow ray past a near, grazing light)
            ro = offset_ray(world, p[i], ng[i], wk)
            with np.errstate(divide="ignore", invalid="ignore"):
                to_plane = dot(y - ro, nrm) / dot(wk, nrm) * (1.0 - 1e-4)
            wi[i], dist[i] = wk, np.where(ok, to_plane, 0.0)
            pdf_l[i] = np.where(ok, pdf, 0.0)
            with np.errstate(divide="ignore", invalid="ignore"):
                Li[i] = np.where(ok[:, None], lt.radiance / np.where(ok, pdf, 1.0)[:, None], 0.0)
            valid[i] &= ok
        elif lt.kind == "sphere":
            dc = lt.center - p[i]
            d2, r2 = dot(dc, dc), lt.radius ** 2
            ok = d2 > r2
            omc = sphere_cone_one_minus_cos(r2, np.where(ok, d2, 2.0 * r2))
            kk = u[i, 1] * omc
            cos_t, sin_t = 1.0 - kk, np.sqrt(np.maximum(0.0, kk * (2.0 - kk)))
            axis = dc / np.sqrt(np.where(ok, d2, 1.0))[:, None]
            t, b = make_basis(axis)
            wk = local_to_world(axis, t, b, sin_t, cos_t, 2.0 * np.pi * u[i, 2])
            pdf = sel / (2.0 * np.pi * omc)
            oc = offset_ray(world, p[i], ng[i], wk) - lt.center
            bb = dot(oc, wk)
            t_near = -bb - np.sqrt(np.maximum(0.0, bb * bb - (dot(oc, oc) - r2)))
            wi[i], dist[i] = wk, np.where(ok, t_near * (1.0 - 1e-4), 0.0)
            pdf_l[i] = np.where(ok, pdf, 0.0)
            Li[i] = np.where(ok[:, None], lt.radiance / pdf[:, None], 0.0)
            valid[i] &= ok
        elif lt.kind == "point":
            d = lt.position - p[i]
            d2 = dot(d, d)
            r = np.sqrt(d2)
            wi[i], dist[i] = d / r[:, None], r
            Li[i] = lt.intensity / (d2 * sel)[:, None]
            delta[i] = True
        else:
            if lt.delta:
                wi[i] = lt.direction
                Li[i] = lt.radiance / sel[:, None]
                delta[i] = True
            else:
                cos_t = 1.0 - u[i, 1] * (1.0 - lt.cos_max)
                sin_t = np.sqrt(np.maximum(0.0, 1.0 - cos_t * cos_t))
                dn = np.tile(lt.direction, (len(i), 1))
                t, b = make_basis(dn)
                wi[i] = local_to_world(dn, t, b, sin_t, cos_t, 2.0 * np.pi * u[i, 2])
                pdf_l[i] = sel / lt.solid_angle
                Li[i] = lt.radiance / pdf_l[i][:, None]
    nol = dot(n, wi)
    valid &= nol > 0.0
    fm, fg = brdf_eval(s, n, wo, wi, world.has_specular)
    valid &= np.max(fm + fg, axis=1) > 0.0
    delta &= li < MAX_SHADOW_CODE                 # codes for the first 7 lights (lib/shadow.glsl)
    codes = np.where(delta, -(li + 1.0), 0.0)     # unless it is valid and unblocked, below
    i = np.nonzero(valid)[0]
    if len(i) == 0:
        return L_m, L_g, codes
    blocked = occluded(world, offset_ray(world, p[i], ng[i], wi[i]), wi[i], dist[i])
    i = i[~blocked]
    codes[i] = np.where(delta[i], li[i] + 1.0, 0.0)
    w = np.ones(len(i))
    mis = pdf_l[i] > 0.0
    if mis.any():
        pb = brdf_pdf(s.take(i), n[i], wo[i], wi[i], p_glossy[i], world.has_specular)
        w = np.where(mis, power_heuristic(pdf_l[i], pb), 1.0)
    scale = (nol[i] * w)[:, None] * Li[i]
    L_m[i] = fm[i] * scale
    L_g[i] = fg[i] * scale
    return L_m, L_g, codes
