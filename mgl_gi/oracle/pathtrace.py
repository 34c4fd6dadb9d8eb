"""Oracle of stage 2 (glsl/pathtrace.glsl): the 1-spp path tracer with NEE and MIS, in NumPy.

Written from the maths (DESIGN.md; the paper's eq. 3, 5, 7, 8), vectorized over
pixels (paths are index arrays that shrink as paths end), float64. It draws the
very same random numbers as the shader, so a GL frame and an oracle frame can be
compared pixel by pixel; they part only where float32 and float64 disagree about
a discrete event (an edge, a grazing hit, a light's border).

The shared sampling protocol (what must match the GLSL for that; each lib module's
docstring gives the details of its part):

- Random numbers: rand4(pixel, sample, stream) of oracle/lib/rng.py; stream 0 is
  the film jitter, 1 + 2k the light sample, 2 + 2k the BSDF sample and 33 + k the
  extra light sample (alias coins) at scattering event k = 0 .. bounces - 1. With
  sampler "blue_noise" (the default, as the GL pass's), the first BSDF sample's direction
  numbers (.y, .z of stream 2 at k = 0) are lib/rng.blue_noise_2d's (mgl_gi/blue_noise.py),
  at the sequence index lib/rng.blue_noise_index(frame, sample).
- Primary vertex: with `jitter`, a ray through pixel + u.xy (stream 0), traced;
  without, the G-buffer (pixel centres): its position, its camera-facing normal
  (used as both shading and geometric normal) and its object id. On the sky the
  pixel gets the sky and sun discs seen directly (weight 1) in emission and radiance.
- `bounces` scattering events (DESIGN.md's counting: 0 = emission only, 1 = direct
  light). At each: p_glossy from the lobe rule (lib/brdf.py); NEE (lib/lights.py);
  then one BSDF sample; the path ends when its throughput is 0; the new ray starts
  at the offset origin (lib/world.offset_ray). An escaping ray adds the sky and the
  MIS-weighted sun discs and ends; a hit adds the emission of a front face, MIS-weighted
  (power heuristic) against NEE if the object is a light (quad lights, emissive spheres,
  boxes, quads) and the BSDF direction was not a delta one; the light density is that of
  NEE at the vertex the ray left (its point and shading normal: the selection depends on
  them).
- Emission counts on front faces only (the outward side; quads: edge1 x edge2).
- The split (eq. 7, 8): what the first scattering event's NEE gives through the matte
  lobe, and everything behind a first BSDF sample's matte weight, is `diffuse`;
  the glossy lobe's share is `specular`. Later events carry the sum of both lobes.
  Stored demodulated: diffuse / kd, specular / ks per channel (0 where the factor is
  <= 1e-8), kd and ks from lib/brdf.demodulation_factors at the primary vertex.
  `radiance` = emission + both sums (not demodulated).
- A sample whose value is not finite is replaced by 0 (per buffer); spp samples are
  averaged.
- `reflection_t` (the GL side's specular.w, sample 0's): the distance to what the first
  BSDF ray hit when that first sample picked the glossy lobe (SKY_DISTANCE when it
  escaped), 0 otherwise (matte lobe, or the path ended before the ray).
- `shadow_codes` (the GL side's diffuse.w, sample 0's): the primary vertex's NEE sample as a
  delta-light visibility code (glsl/lib/shadow.glsl): i + 1 where it was delta light i's (a
  point light, a sun of angle 0) and that light lights the point, -(i + 1) where it does not
  (occluded, facing away), 0 for an area light's sample, none, or the sky.
"""
from __future__ import annotations

import numpy as np

from ..blue_noise import masks
from ..scene import model as m
from .lib.brdf import brdf_sample, demodulation_factors, dot, glossy_lobe_probability
from .lib.camera import make_view, pixel_grid, ray_directions
from .lib.lights import direct_light, escaped_radiance, light_hit_pdf, power_heuristic
from .lib.rng import (STREAM_JITTER, blue_noise_2d, blue_noise_index, rand4, stream_bsdf, stream_light,
                      stream_light_extra)
from .lib.shapes import trace
from .lib.world import World, build_world, offset_ray
from .prepass import prepass

BUFFERS = ("diffuse", "specular", "emission", "radiance")
SKY_DISTANCE = 1e4      # reflection_t of a first glossy bounce that escaped


def _demodulate(v: np.ndarray, factor: np.ndarray) -> np.ndarray:
    ok = factor > 1e-8
    return np.where(ok, v / np.where(ok, factor, 1.0), 0.0)


def _finite_or_zero(v: np.ndarray) -> np.ndarray:
    return np.where(np.all(np.isfinite(v), axis=1, keepdims=True), v, 0.0)


def _one_sample(world: World, view, px, py, sample, frame, seed, bounces, jitter, gbuffer, frame_jitter=(0.0, 0.0),
                ranks=None, blue_noise_t=0):
    N = len(px)
    out = {k: np.zeros((N, 3)) for k in BUFFERS}
    out["reflection_t"] = np.zeros((N, 1))
    out["shadow_codes"] = np.zeros(N)
    if jitter:
        film = np.stack([px, py], axis=1) + rand4(px, py, sample, STREAM_JITTER, frame, seed)[:, :2]
        rd = ray_directions(view, film)
        t, obj, nrm = trace(world, np.tile(view.position, (N, 1)), rd)
        p = view.position + t[:, None] * rd
        front = dot(rd, nrm) < 0.0
        ng = nrm
        n = np.where(front[:, None], nrm, -nrm)
    else:
        rd = ray_directions(view, np.stack([px + 0.5 + frame_jitter[0], py + 0.5 + frame_jitter[1]], axis=1))
        obj = np.rint(gbuffer["object_id"].reshape(-1)).astype(np.int64)
        p = gbuffer["position"].reshape(N, -1)[:, :3].astype(np.float64)
        nf = gbuffer["normal"].reshape(N, -1).astype(np.float64)
        n = ng = nf[:, :3]
        front = nf[:, 3] > 0.0
    miss = obj < 0
    sky = escaped_radiance(world, rd[miss], np.zeros(int(miss.sum())))
    out["emission"][miss] = sky
    out["radiance"][miss] = sky

    pix = np.nonzero(~miss)[0]                 # the pixels whose path goes on
    S = world.surfaces_of(obj[pix])
    P, Nn, NG, WO = p[pix], n[pix], ng[pix], -rd[pix]
    emission = np.where(front[pix, None], S.emission, 0.0)
    kd, ks = demodulation_factors(S, Nn, WO, world.has_specular)
    M = len(pix)
    acc_d, acc_g = np.zeros((M, 3)), np.zeros((M, 3))
    alive = np.arange(M)                       # rows of acc_d / acc_g still being traced
    bd, bg = np.ones((M, 3)), np.ones((M, 3))
    obj_light = np.array([o.light for o in world.objects], dtype=np.int64)
    for k in range(bounces):
        if len(alive) == 0:
            break
        qx, qy = px[pix[alive]], py[pix[alive]]
        pg = glossy_lobe_probability(S, Nn, WO, world.has_specular)
        lm, lg, codes = direct_light(world, S, P, Nn, NG, WO, pg, rand4(qx, qy, sample, stream_light(k), frame, seed),
                                     rand4(qx, qy, sample, stream_light_extra(k), frame, seed))
        if k == 0:
            out["shadow_codes"][pix[alive]] = codes
            acc_d[alive] += lm
            acc_g[alive] += lg
        else:
            acc_d[alive] += bd * (lm + lg)
            acc_g[alive] += bg * (lm + lg)
        u_bsdf = rand4(qx, qy, sample, stream_bsdf(k), frame, seed)
        if k == 0 and ranks is not None:
            u_bsdf[:, 1:3] = blue_noise_2d(qx, qy, blue_noise_t, seed, ranks)
        bs = brdf_sample(S, Nn, WO, u_bsdf, pg, world.has_specular)
        glossy_pick = u_bsdf[:, 0] < pg
        if k == 0:
            bd, bg = bs.weight_matte, bs.weight_glossy
        else:
            w = bs.weight_matte + bs.weight_glossy
            bd, bg = bd * w, bg * w
        keep = np.max(bd + bg, axis=1) > 0.0
        alive, bd, bg, P, NG, Nn = alive[keep], bd[keep], bg[keep], P[keep], NG[keep], Nn[keep]
        wi, pdf_b = bs.wi[keep], np.where(bs.delta, 0.0, bs.pdf)[keep]
        ro = offset_ray(world, P, NG, wi)
        t, o2, nrm2 = trace(world, ro, wi)
        esc = o2 < 0
        if k == 0:            # the first glossy bounce's distance (the shader's reflection_t)
            g = glossy_pick[keep]
            out["reflection_t"][pix[alive[g]], 0] = np.where(esc[g], SKY_DISTANCE, t[g])
        if esc.any():
            le = escaped_radiance(world, wi[esc], pdf_b[esc], P[esc], Nn[esc])
            acc_d[alive[esc]] += bd[esc] * le
            acc_g[alive[esc]] += bg[esc] * le
        h = ~esc
        alive, bd, bg, ro, wi, pdf_b, t, o2, nrm2, P, Nn = (
            x[h] for x in (alive, bd, bg, ro, wi, pdf_b, t, o2, nrm2, P, Nn))
        S2 = world.surfaces_of(o2)
        front2 = dot(wi, nrm2) < 0.0
        lit = front2 & (np.max(S2.emission, axis=1) > 0.0)
        w = np.ones(len(o2))
        li = obj_light[o2]
        mis = lit & (li >= 0) & (pdf_b > 0.0)
        if mis.any():
            w[mis] = power_heuristic(pdf_b[mis], light_hit_pdf(world, li[mis], P[mis], Nn[mis], wi[mis], t[mis],
                                                               nrm2[mis]))
        e = np.where(lit[:, None], S2.emission * w[:, None], 0.0)
        acc_d[alive] += bd * e
        acc_g[alive] += bg * e
        P = ro + t[:, None] * wi
        NG = nrm2
        Nn = np.where(front2[:, None], nrm2, -nrm2)
        WO = -wi
        S = S2
    out["diffuse"][pix] = _demodulate(acc_d, kd)
    out["specular"][pix] = _demodulate(acc_g, ks)
    out["emission"][pix] = emission
    out["radiance"][pix] = emission + acc_d + acc_g
    return out


def pathtrace(scene: m.Scene, width: int, height: int, bounces: int, seed: int, frame: int = 0, spp: int = 1,
              jitter: bool = False, gbuffer: dict | None = None, sdf_max_steps: int = 256,
              sdf_rel_eps: float = 2e-4, light_selection: str = "auto",
              frame_jitter: tuple[float, float] = (0.0, 0.0), first_sample: int = 0,
              sampler: str = "blue_noise") -> dict[str, np.ndarray]:
    """diffuse, specular, emission, radiance (each H x W x 3, float64) of `spp` samples,
    reflection_t (H x W: the first sample's, the specular buffer's .w) and shadow_codes (H x W:
    the first sample's first-vertex delta-light visibility codes, glsl/lib/shadow.glsl, the
    diffuse buffer's .w).

    The samples are the frame's sample indices first_sample .. first_sample + spp - 1 (the
    GL pass's FrameContext.sample_offset: a still frame's warm-up renders it again with
    other indices).

    Without jitter the primary vertices come from `gbuffer` (a dict with position,
    normal, object_id, e.g. the GL prepass read back), or from oracle.prepass when
    it is None, whose rays go through the pixel centres moved by `frame_jitter` (pixels:
    mgl_gi/jitter.py). `light_selection` as the GL pass's parameter of that name (auto,
    uniform, power, importance), `sampler` as its parameter of that name (blue_noise,
    independent).
    """
    if sampler not in ("blue_noise", "independent"):
        raise ValueError(f"pathtrace: unknown sampler '{sampler}' (blue_noise, independent)")
    ranks = masks() if sampler == "blue_noise" else None
    world = build_world(scene, frame, sdf_max_steps, sdf_rel_eps, light_selection)
    view = make_view(scene.camera.at(frame), width, height)
    px, py = pixel_grid(width, height)
    if not jitter and gbuffer is None:
        gbuffer = prepass(scene, width, height, frame, sdf_max_steps, sdf_rel_eps, frame_jitter)
    sums = {k: np.zeros((width * height, 3)) for k in BUFFERS}
    for s in range(first_sample, first_sample + spp):
        one = _one_sample(world, view, px, py, s, frame, seed, bounces, jitter, gbuffer, frame_jitter, ranks,
                          blue_noise_index(frame, s))
        for k in BUFFERS:
            sums[k] += _finite_or_zero(one[k])
        if s == first_sample:
            reflection_t = one["reflection_t"].reshape(height, width)
            shadow_codes = one["shadow_codes"].reshape(height, width)
    out = {k: (v / spp).reshape(height, width, 3) for k, v in sums.items()}
    out["reflection_t"] = reflection_t
    out["shadow_codes"] = shadow_codes
    return out
