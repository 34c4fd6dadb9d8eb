"""How next-event estimation picks one light per shading point (the policy and its alias tables).

Three strategies, each with an exact probability for every light at every point (MIS needs it):

- "uniform": 1 / n.
- "power": proportional to each light's estimated power, from an alias table (O(1) per sample,
  whatever n). Power: a quad, sphere, box or mesh emitter of luminance L and area A emits
  pi L A (one-sided); a point light 4 pi I; a sun E pi R^2, R the radius of the finite scene's
  bounding sphere (its flux through the scene's cross-section).
- "importance": proportional to a bound on each light's unshadowed irradiance at the point
  (pbrt-v4's LightBounds::Importance: power over squared distance, the emitter's normal cone and
  the receiver's cosine, both widened by the angle the light's bounding sphere subtends), the sun
  included with E cos(theta_i). O(n) per sample (the MIS weights of the vertex's BSDF ray reuse
  the n values), so only for few lights.

"auto" is "importance" up to IMPORTANCE_MAX_LIGHTS lights and "power" beyond ("uniform" for a
single light: the same probability, 1, at no cost). "none" turns
next-event estimation off (BSDF sampling alone, every emitter hit counted whole; point lights
and delta suns then give nothing): a reference for tests and a baseline for measurements.

Measured (tools/compare_variance.py, 160x90, 4 bounces, relMSE of the raw estimate against a
4096-spp Mitsuba 3 reference; the README's "Light sampling" section has the whole table):

| scene (frames) | spp | uniform | power | importance | Mitsuba 3 (uniform) |
|---|---|---|---|---|---|
| paper_room (10-23): sun + emissive cube | 4 | 0.872 | 0.564 | 0.581 | 2.19 |
| | 32 | 0.156 | 0.0736 | 0.0659 | 0.229 |
| corridor_lamps (0-5): 8 small lamps | 4 | 0.330 | = uniform | 0.0366 | 0.333 |
| | 32 | 0.0415 | = uniform | 0.00471 | 0.0412 |

Uniform selection gives the paper room's sun half the samples (the trap an earlier attempt fell
into); power selection fixes that but not local lights (the corridor: every lamp has the same
power, so the alias table is the uniform choice); per-point importance does both, for 11% more path-trace time than uniform on the
corridor (8 lights) and 12% on the paper room (2), hence "auto". With a single light all are one.
Beyond IMPORTANCE_MAX_LIGHTS the power alias table keeps the cost per sample constant (1,000
point lights: 0.6x the pass time of 10 with importance, tests/test_lights.py); a light BVH
(pbrt-v4's BVHLightSampler) would keep per-point quality there and is not built.
"""
from __future__ import annotations

import numpy as np

LIGHT_SELECTIONS = ("auto", "uniform", "power", "importance", "none")
IMPORTANCE_MAX_LIGHTS = 16


def resolve_light_selection(requested: str, num_lights: int) -> str:
    """The strategy a render uses: `requested`, with "auto" decided by the number of lights."""
    if requested not in LIGHT_SELECTIONS:
        from ..errors import MglGiError
        raise MglGiError(f"unknown light selection '{requested}' (choose from {', '.join(LIGHT_SELECTIONS)})")
    if requested != "auto":
        return requested
    if num_lights <= 1:
        return "uniform"                 # the same probability (1), without the importance loops
    return "importance" if num_lights <= IMPORTANCE_MAX_LIGHTS else "power"


def alias_table(weights) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Walker's alias table for the distribution proportional to `weights` (Vose's construction).

    Returns (pmf float64, probability float32, alias int32). Sampling with one uniform index
    j = min(floor(u n), n - 1) and a coin c: j if c < probability[j] else alias[j]; it picks i
    with exactly pmf[i] (up to the float32 rounding of the probabilities). All-zero or
    non-finite weights fall back to uniform.
    """
    w = np.asarray(weights, dtype=np.float64).ravel()
    n = len(w)
    if n == 0:
        return np.zeros(0), np.zeros(0, np.float32), np.zeros(0, np.int32)
    w = np.where(np.isfinite(w) & (w > 0.0), w, 0.0)
    total = w.sum()
    pmf = w / total if total > 0.0 and np.isfinite(total) else np.full(n, 1.0 / n)
    scaled = pmf * n
    prob = np.ones(n)
    alias = np.arange(n, dtype=np.int64)
    small = [i for i in range(n) if scaled[i] < 1.0]
    large = [i for i in range(n) if scaled[i] >= 1.0]
    while small and large:
        s, g = small.pop(), large.pop()
        prob[s], alias[s] = scaled[s], g
        scaled[g] = (scaled[g] + scaled[s]) - 1.0
        (small if scaled[g] < 1.0 else large).append(g)
    for i in small + large:            # what is left is 1 up to rounding
        prob[i], alias[i] = 1.0, i
    return pmf, prob.astype(np.float32), alias.astype(np.int32)


def alias_table_pmf(prob: np.ndarray, alias: np.ndarray) -> np.ndarray:
    """The distribution an alias table actually samples (for tests): P(i) = (prob_i + sum over
    j aliased to i of (1 - prob_j)) / n."""
    n = len(prob)
    p = np.asarray(prob, np.float64).copy()
    np.add.at(p, np.asarray(alias), 1.0 - np.asarray(prob, np.float64))
    return p / n
