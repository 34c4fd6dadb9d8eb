"""The factored BRDF of eq. 3 and its per-lobe importance sampling, vectorized (float64).

    f(wi, wo) = m (1 - F)^2 + g F                                   (eq. 3)
    m = albedo (1 - metallic) / pi                                  (Lambert)
    g = D(h) G1(wi) G1(wo) / (4 |n.wi| |n.wo|),  alpha = roughness^2 (GGX, separable Smith)
    F = F0 + (1 - F0) (1 - h.wo)^5,  F0 = mix(specular, albedo, metallic)   (Schlick)
    F = 0 without a specular lobe (specular = metallic = 0): pure Lambert (DESIGN.md)

The two lobes are returned apart: f_matte = m (1 - F)^2 and f_glossy = g F.

Shared protocol with glsl/lib/brdf.glsl (the per-pixel comparison depends on it):
- `has_specular` mirrors the HAS_SPECULAR variant (some object's material has a
  specular lobe, mgl_gi.scene.features): without it f_glossy = 0, ks = 0 and the
  glossy lobe is never picked. F still enters f_matte (F0 = 0 there anyway).
- Delta threshold: alpha < DELTA_ALPHA = 1e-3 is a perfect mirror; its f_glossy
  is 0 in evaluation (a delta cannot be hit by a chosen direction).
- Demodulation factors (eq. 7, 8) at the mirror direction ws, where h = n:
  kd = (1 - F(n.wo))^2 albedo (1 - metallic), ks = F(n.wo).
- Lobe probability: p_glossy = lum(ks) / (lum(ks) + lum(kd)), 0 when both are 0,
  luminance with Rec. 709 weights (0.2126, 0.7152, 0.0722).
- Sampling with u = rand4 of the BSDF stream: u.x < p_glossy picks the glossy lobe.
  Matte (eq. 5, cosine): phi = 2 pi u.y, sin theta = sqrt(u.z), cos theta = sqrt(1 - u.z).
  Glossy (GGX normal distribution of h): phi = 2 pi u.y,
  cos^2 theta_h = (1 - u.z) / (1 + (alpha^2 - 1) u.z), wi = reflect(-wo, h).
  Delta: wi = reflect(-wo, n), weight_glossy = F(n.wo) / p_glossy, pdf 0.
  Tangent frame around n: Duff et al. 2017 (see `make_basis`).
- The density is the one-sample mixture
  pdf = (1 - p_glossy) cos/pi + p_glossy D(n.h) (n.h) / (4 max(wo.h, 1e-8)) (the
  glossy part absent for a delta lobe), and the weights are f_lobe |n.wi| / pdf.
  A direction below the surface (n.wi <= 0) ends the path (zero weights).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

DELTA_ALPHA = 1e-3
LUMA = np.array([0.2126, 0.7152, 0.0722])


def dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise dot product of (N, 3) arrays."""
    return np.einsum("ij,ij->i", a, b)


def normalize(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def luminance(c: np.ndarray) -> np.ndarray:
    return c @ LUMA


def reflect(i: np.ndarray, n: np.ndarray) -> np.ndarray:
    """GLSL reflect: i - 2 (n.i) n."""
    return i - 2.0 * dot(n, i)[:, None] * n


def make_basis(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Tangent and bitangent of unit vectors n (N, 3): Duff et al. 2017, "Building an
    Orthonormal Basis, Revisited", with the sign taken as +1 for n.z >= 0."""
    s = np.where(n[:, 2] >= 0.0, 1.0, -1.0)
    a = -1.0 / (s + n[:, 2])
    c = n[:, 0] * n[:, 1] * a
    t = np.stack([1.0 + s * n[:, 0] ** 2 * a, s * c, -s * n[:, 0]], axis=1)
    b = np.stack([c, s + n[:, 1] ** 2 * a, -n[:, 1]], axis=1)
    return t, b


def local_to_world(n, t, b, sin_t, cos_t, phi) -> np.ndarray:
    d = (t * (sin_t * np.cos(phi))[:, None] + b * (sin_t * np.sin(phi))[:, None] + n * cos_t[:, None])
    return normalize(d)


@dataclass
class Surfaces:
    """Material parameters of N shading points (one row each)."""
    albedo: np.ndarray      # (N, 3)
    roughness: np.ndarray   # (N,)
    metallic: np.ndarray    # (N,)
    specular: np.ndarray    # (N,)
    emission: np.ndarray    # (N, 3)

    def take(self, idx) -> "Surfaces":
        return Surfaces(self.albedo[idx], self.roughness[idx], self.metallic[idx], self.specular[idx],
                        self.emission[idx])

    @property
    def alpha(self) -> np.ndarray:
        return self.roughness ** 2

    @property
    def delta(self) -> np.ndarray:
        return self.alpha < DELTA_ALPHA

    @property
    def has_lobe(self) -> np.ndarray:
        """A specular lobe at all: specular > 0 or metallic > 0 (else pure Lambert, F = 0)."""
        return (self.specular > 0.0) | (self.metallic > 0.0)

    @property
    def f0(self) -> np.ndarray:
        m = self.metallic[:, None]
        return self.specular[:, None] * (1.0 - m) + self.albedo * m

    @staticmethod
    def uniform(n: int, albedo=(1.0, 1.0, 1.0), roughness=1.0, metallic=0.0, specular=0.04,
                emission=(0.0, 0.0, 0.0)) -> "Surfaces":
        """N copies of one material (handy for tests)."""
        return Surfaces(np.tile(np.asarray(albedo, float), (n, 1)), np.full(n, float(roughness)),
                        np.full(n, float(metallic)), np.full(n, float(specular)),
                        np.tile(np.asarray(emission, float), (n, 1)))


def fresnel_schlick(f0: np.ndarray, cos_theta: np.ndarray) -> np.ndarray:
    k = 1.0 - np.clip(cos_theta, 0.0, 1.0)
    return f0 + (1.0 - f0) * (k ** 5)[:, None]


def surface_fresnel(s: Surfaces, cos_theta: np.ndarray) -> np.ndarray:
    """Schlick's F of the surfaces, 0 where they have no specular lobe."""
    return np.where(s.has_lobe[:, None], fresnel_schlick(s.f0, cos_theta), 0.0)


def ggx_d(noh: np.ndarray, a: np.ndarray) -> np.ndarray:
    a2 = a * a
    d = noh * noh * (a2 - 1.0) + 1.0
    with np.errstate(divide="ignore", invalid="ignore"):   # 0/0 for a mirror at h = n: masked by callers
        return a2 / (np.pi * d * d)


def smith_g1(nov: np.ndarray, a: np.ndarray) -> np.ndarray:
    a2 = a * a
    return 2.0 * nov / (nov + np.sqrt(a2 + (1.0 - a2) * nov * nov))


def demodulation_factors(s: Surfaces, n, wo, has_specular: bool = True):
    """kd = (1 - F(ws))^2 albedo (1 - metallic) and ks = F(ws) (eq. 7, 8), F at h = n."""
    fs = surface_fresnel(s, dot(n, wo))
    kd = (1.0 - fs) ** 2 * s.albedo * (1.0 - s.metallic)[:, None]
    ks = fs if has_specular else np.zeros_like(fs)
    return kd, ks


def glossy_lobe_probability(s: Surfaces, n, wo, has_specular: bool = True) -> np.ndarray:
    if not has_specular:
        return np.zeros(len(n))
    kd, ks = demodulation_factors(s, n, wo, True)
    g, m = luminance(ks), luminance(kd)
    tot = g + m
    return np.where(tot > 0.0, g / np.where(tot > 0.0, tot, 1.0), 0.0)


def brdf_eval(s: Surfaces, n, wo, wi, has_specular: bool = True):
    """f_matte, f_glossy (N, 3) for unit directions wi, wo; zero unless both lie above n."""
    nol, nov = dot(n, wi), dot(n, wo)
    ok = (nol > 0.0) & (nov > 0.0)
    h = normalize(wi + wo)
    F = surface_fresnel(s, dot(wo, h))
    # (1 - F)^2 of eq. 3 taken as (1 - F(n.wi)) (1 - F(n.wo)): equal to it at the mirror
    # direction, where eq. 7 factors it out, reciprocal, and it never creates energy.
    fm = ((1.0 - surface_fresnel(s, nol)) * (1.0 - surface_fresnel(s, nov))) * s.albedo \
        * (1.0 - s.metallic)[:, None] / np.pi
    fg = np.zeros_like(fm)
    if has_specular:
        a = s.alpha
        with np.errstate(divide="ignore", invalid="ignore"):
            g = ggx_d(dot(n, h), a) * smith_g1(nol, a) * smith_g1(nov, a) / (4.0 * nol * nov)
        g = np.where(ok & ~s.delta, g, 0.0)
        fg = F * g[:, None]
    fm = np.where(ok[:, None], fm, 0.0)
    return fm, fg


def brdf_pdf(s: Surfaces, n, wo, wi, p_glossy, has_specular: bool = True) -> np.ndarray:
    """Solid-angle density of the one-sample lobe mixture (the delta lobe excluded)."""
    nol = dot(n, wi)
    pdf = (1.0 - p_glossy) * nol / np.pi
    if has_specular:
        h = normalize(wi + wo)
        a = s.alpha
        noh = dot(n, h)
        g = p_glossy * ggx_d(noh, a) * noh / (4.0 * np.maximum(dot(wo, h), 1e-8))
        pdf = pdf + np.where(s.delta, 0.0, g)
    return np.where(nol > 0.0, pdf, 0.0)


@dataclass
class BrdfSample:
    wi: np.ndarray              # (N, 3)
    weight_matte: np.ndarray    # (N, 3) f_matte |n.wi| / pdf
    weight_glossy: np.ndarray   # (N, 3) f_glossy |n.wi| / pdf (F / p_glossy for a delta)
    pdf: np.ndarray             # (N,) mixture density; 0 for the delta lobe or a failed sample
    delta: np.ndarray           # (N,) bool: the mirror lobe was taken


def brdf_sample(s: Surfaces, n, wo, u, p_glossy, has_specular: bool = True) -> BrdfSample:
    """Samples one lobe, then a direction in it (u: (N, 4), the BSDF stream's numbers)."""
    N = len(n)
    t, b = make_basis(n)
    phi = 2.0 * np.pi * u[:, 1]
    glossy = u[:, 0] < p_glossy
    delta = glossy & s.delta
    # Matte lobe: cosine-weighted hemisphere (eq. 5).
    sin_m = np.sqrt(u[:, 2])
    cos_m = np.sqrt(np.maximum(0.0, 1.0 - u[:, 2]))
    wi = local_to_world(n, t, b, sin_m, cos_m, phi)
    # Glossy lobe: a GGX half vector, reflected.
    a = s.alpha
    cos2 = (1.0 - u[:, 2]) / (1.0 + (a * a - 1.0) * u[:, 2])
    h = local_to_world(n, t, b, np.sqrt(np.maximum(0.0, 1.0 - cos2)), np.sqrt(cos2), phi)
    wi_g = 2.0 * dot(wo, h)[:, None] * h - wo
    wi = np.where(glossy[:, None], wi_g, wi)
    wi = np.where(delta[:, None], reflect(-wo, n), wi)

    nol = dot(n, wi)
    pdf = brdf_pdf(s, n, wo, wi, p_glossy, has_specular)
    live = ~delta & (nol > 0.0) & (pdf > 0.0)
    fm, fg = brdf_eval(s, n, wo, wi, has_specular)
    scale = np.where(live, nol / np.where(live, pdf, 1.0), 0.0)[:, None]
    wm, wg = fm * scale, fg * scale
    with np.errstate(divide="ignore", invalid="ignore"):
        wd = surface_fresnel(s, dot(n, wo)) / np.where(delta, p_glossy, 1.0)[:, None]
    wg = np.where(delta[:, None], wd, wg)
    wm = np.where(delta[:, None], 0.0, wm)
    pdf = np.where(live, pdf, 0.0)
    return BrdfSample(wi, wm, wg, pdf, delta)
