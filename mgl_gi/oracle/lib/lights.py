"""Next-event estimation with multiple importance sampling, vectorized (float64).

Shared protocol with glsl/lib/lights.glsl:
- One light per shading point, picked uniformly: li = min(floor(u.x n), n - 1),
  the product taken in float32 as on the GPU; selection probability 1/n.
- Quad light: the point corner + u.y edge1 + u.z edge2 (uniform in area); seen
  from behind (cos_l = -wi.n_l <= 0) it gives nothing; solid-angle density
  pdf = d^2 / (area cos_l) / n; the shadow ray runs from the offset origin to (1 - 1e-4) of
  where it meets the light's plane from there.
- Point light: intensity / (d^2 / n), no MIS (a delta light).
- Sun: a delta sun (angle 0) gives irradiance n along its direction; a disc is
  sampled uniformly in its cone, cos theta = 1 - u.y (1 - cos_max), phi = 2 pi u.z,
  in the Duff et al. frame around the sun direction, pdf = 1 / (solid angle n).
  The shadow ray of a sun runs to t = 1e30.
- Nothing for n.wi <= 0, for f = 0, or when the shadow ray (from the offset
  origin) is blocked.
- Light samples of quad lights and sun discs are weighted by the power heuristic
  w = p_light^2 / (p_light^2 + p_brdf^2) against the BSDF's one-sample mixture
  density; BSDF-sampled hits on those lights get the complementary weight (unless
  the direction came from a delta lobe or the camera: weight 1). Emissive objects
  that are not lights are never light-sampled, so BSDF hits count fully.
"""
from __future__ import annotations

import numpy as np

from .brdf import Surfaces, brdf_eval, brdf_pdf, dot, local_to_world, make_basis
from .shapes import occluded
from .world import World, offset_ray

INF = 1e30


def power_heuristic(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    a2, b2 = a * a, b * b
    s = a2 + b2
    return np.where(s > 0.0, a2 / np.where(s > 0.0, s, 1.0), 0.0)


def pick_light(u_x: np.ndarray, num_lights: int) -> np.ndarray:
    """Uniform light selection, the product u.x * n rounded in float32 as in GLSL."""
    x = np.floor(u_x.astype(np.float32) * np.float32(num_lights)).astype(np.int64)
    return np.minimum(x, num_lights - 1)


def quad_light_pdf(world: World, li: np.ndarray, wi: np.ndarray, t: np.ndarray, n_light: np.ndarray) -> np.ndarray:
    """Solid-angle density with which NEE picks the direction wi of a BSDF ray that hit
    quad light li at distance t (n_light: the light's normal)."""
    area = np.array([world.lights[i].area for i in li]) if len(li) else np.zeros(0)
    cos_l = -dot(wi, n_light)
    ok = cos_l > 0.0
    return np.where(ok, t * t / (area * np.where(ok, cos_l, 1.0)) / len(world.lights), 0.0)


def escaped_radiance(world: World, rd: np.ndarray, pdf_brdf: np.ndarray) -> np.ndarray:
    """Radiance along escaping rays: the sky plus sun discs, MIS-weighted where pdf_brdf > 0."""
    L = np.tile(world.environment, (len(rd), 1))
    n = len(world.lights)
    for lt in world.lights:
        if lt.kind != "sun" or lt.delta:
            continue
        inside = rd @ lt.direction >= lt.cos_max
        p_light = 1.0 / (lt.solid_angle * n)
        w = np.where(pdf_brdf > 0.0, power_heuristic(pdf_brdf, np.full(len(rd), p_light)), 1.0)
        L += np.where(inside, w, 0.0)[:, None] * lt.radiance[None, :]
    return L


def direct_light(world: World, s: Surfaces, p, n, ng, wo, p_glossy, u):
    """Direct light at shading points (N,): (L_matte, L_glossy), each (N, 3), the two
    lobes of f |n.wi| Li / pdf, MIS-weighted. u: (N, 4), the light stream's numbers."""
    N = len(p)
    L_m, L_g = np.zeros((N, 3)), np.zeros((N, 3))
    nl = len(world.lights)
    if nl == 0 or N == 0:
        return L_m, L_g
    select = 1.0 / nl
    li = pick_light(u[:, 0], nl)
    wi = np.zeros((N, 3))
    dist = np.full(N, INF)
    Li = np.zeros((N, 3))
    pdf_l = np.zeros(N)
    valid = np.ones(N, bool)
    for k, lt in enumerate(world.lights):
        i = np.nonzero(li == k)[0]
        if len(i) == 0:
            continue
        if lt.kind == "quad":
            y = lt.corner + u[i, 1:2] * lt.edge1 + u[i, 2:3] * lt.edge2
            d = y - p[i]
            d2 = dot(d, d)
            r = np.sqrt(d2)
            w = d / r[:, None]
            cos_l = -(w @ lt.normal)
            ok = cos_l > 0.0
            pdf = select * d2 / (lt.area * np.where(ok, cos_l, 1.0))
            # from the offset origin to just short of the light's plane (as the shader does:
            # measured from p, the offset could carry a shadow ray past a near, grazing light)
            ro = offset_ray(world, p[i], ng[i], w)
            with np.errstate(divide="ignore", invalid="ignore"):
                to_plane = ((y - ro) @ lt.normal) / (w @ lt.normal) * (1.0 - 1e-4)
            wi[i], dist[i] = w, np.where(ok, to_plane, 0.0)
            pdf_l[i] = np.where(ok, pdf, 0.0)
            Li[i] = np.where(ok[:, None], lt.radiance / pdf[:, None], 0.0)
            valid[i] &= ok
        elif lt.kind == "point":
            d = lt.position - p[i]
            d2 = dot(d, d)
            r = np.sqrt(d2)
            wi[i], dist[i] = d / r[:, None], r
            Li[i] = lt.intensity / (d2 * select)[:, None]
        else:
            if lt.delta:
                wi[i] = lt.direction
                Li[i] = lt.radiance / select
            else:
                cos_t = 1.0 - u[i, 1] * (1.0 - lt.cos_max)
                sin_t = np.sqrt(np.maximum(0.0, 1.0 - cos_t * cos_t))
                dn = np.tile(lt.direction, (len(i), 1))
                t, b = make_basis(dn)
                wi[i] = local_to_world(dn, t, b, sin_t, cos_t, 2.0 * np.pi * u[i, 2])
                pdf_l[i] = select / lt.solid_angle
                Li[i] = lt.radiance / pdf_l[i][:, None]
    nol = dot(n, wi)
    valid &= nol > 0.0
    fm, fg = brdf_eval(s, n, wo, wi, world.has_specular)
    valid &= np.max(fm + fg, axis=1) > 0.0
    i = np.nonzero(valid)[0]
    if len(i) == 0:
        return L_m, L_g
    blocked = occluded(world, offset_ray(world, p[i], ng[i], wi[i]), wi[i], dist[i])
    i = i[~blocked]
    w = np.ones(len(i))
    mis = pdf_l[i] > 0.0
    if mis.any():
        pb = brdf_pdf(s.take(i), n[i], wo[i], wi[i], p_glossy[i], world.has_specular)
        w = np.where(mis, power_heuristic(pdf_l[i], pb), 1.0)
    scale = (nol[i] * w)[:, None] * Li[i]
    L_m[i] = fm[i] * scale
    L_g[i] = fg[i] * scale
    return L_m, L_g
