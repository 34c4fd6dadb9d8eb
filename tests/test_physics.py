"""Physics the renderer must obey whatever its code looks like: furnaces, a Lambert plane under
a uniform sky, energy never gained, reproducible seeds, and the BRDF's reciprocity and energy.

The closed-form cases without emitters in view of NEE have zero variance by construction
(every path sample has the same value), so they hold per pixel at one sample, on the GL side and
in the oracle alike. Where the emitters are lights for next-event estimation (the furnace's
emissive walls and objects), MIS splits each sample between two estimators whose sum is exact
only in expectation: those cases check the mean, with the tolerance from the samples' spread.
"""
from __future__ import annotations

import dataclasses
import functools

import numpy as np
import pytest

from mgl_gi.oracle.lib.brdf import Surfaces, brdf_eval, brdf_pdf, brdf_sample, glossy_lobe_probability
from mgl_gi.oracle.pathtrace import pathtrace

from gl_backends import on_both_backends
from oracle_support import render_gl, scene_from_toml
from scenes import furnace, sky_plane

W, H = 32, 18


def _render(impl, gl_ctx, s, bounces, seed=1, spp=1, jitter=False, w=W, h=H):
    """radiance (H x W x 3) from the GL or from the oracle."""
    if impl == "gl":
        return render_gl(gl_ctx, s, w, h, bounces=bounces, seed=seed, spp=spp, jitter=jitter)[1]["radiance"][..., :3]
    return pathtrace(s, w, h, bounces, seed, spp=spp, jitter=jitter)["radiance"]


FURNACE = [("01-b0", 0, False), ("02-b1", 1, False), ("03-b2", 2, False), ("04-b4", 4, False),
           ("05-b4-jitter", 4, True), ("06-b8", 8, False)]
FURNACE_SPP = {"gl": 64, "oracle": 16}


@on_both_backends
@pytest.mark.parametrize("impl", ["gl", "oracle"])
@pytest.mark.parametrize("case,bounces,jitter", FURNACE, ids=[c[0] for c in FURNACE])
def test_furnace(gl_ctx, impl, case, bounces, jitter):
    """Inside a closed box whose every surface has albedo a and emission E, radiance is
    E sum_{k=0..bounces} a^k everywhere (each scattering event returns a times what arrives,
    and what arrives is again the same everywhere).

    With 0 bounces every sample is exactly E: per pixel at 1 spp, 1e-5 relative (float32).
    Beyond, the walls, the sphere and the box are lights for NEE (the torus is not: an SDF), so
    a sample is MIS's sum of a light and a BSDF estimate, exact only in expectation. At 64 spp
    (GL; 16 for the oracle): the image mean within 5 of its standard errors + 1e-5, the standard
    error from the pixels' own spread (in a furnace every pixel has the same expectation, so the
    spread is noise alone; measured 1.2-1.5% per pixel at 64 spp, a standard error of ~3e-4);
    a bias such as a lost light sample or a doubly counted emitter is 1-30%. And no pixel more
    than 8 of those standard deviations off (Gaussian tails reach ~3.5 over these 576 pixels; a
    ray leaking out between the quads or through the torus makes a dark outlier)."""
    a, E = 0.6, 0.5
    expect = E * sum(a ** k for k in range(bounces + 1))
    spp = 1 if bounces == 0 else FURNACE_SPP[impl]
    r = _render(impl, gl_ctx, furnace(a, E), bounces, jitter=jitter, spp=spp) / expect
    err = np.abs(r - 1.0)
    if bounces == 0:
        assert err.max() <= 1e-5, f"{impl} {case}: {np.mean(err > 1e-5):.4f} of pixels off, worst {err.max():.3g}"
        return
    spread = float(r.std())
    se = spread / np.sqrt(r.size)
    assert 0.0 < spread < 0.05, f"{impl} {case}: per-pixel spread {spread:.4f}"
    assert abs(r.mean() - 1.0) <= 5.0 * se + 1e-5, f"{impl} {case}: mean {r.mean():.5f}, standard error {se:.1e}"
    assert err.max() <= 8.0 * spread, f"{impl} {case}: a pixel {err.max():.3f} off, spread {spread:.4f}"


@on_both_backends
@pytest.mark.parametrize("impl", ["gl", "oracle"])
@pytest.mark.parametrize("bounces,jitter", [(0, False), (1, False), (2, True), (4, False)])
def test_lambert_plane_under_uniform_sky(gl_ctx, impl, bounces, jitter):
    """An infinite Lambert plane of albedo rho under a uniform sky L_sky, nothing else: the plane
    shows rho L_sky for bounces >= 1 (the irradiance is pi L_sky from the whole upper
    hemisphere, times rho / pi) and black for bounces = 0; the sky shows L_sky. Every sample
    has this value (a cosine-sampled ray above a plane always escapes): 1e-6 relative."""
    s = sky_plane()
    sky, rho = np.array(s.environment.radiance), np.array(s.materials["ground"].albedo)
    L = _render(impl, gl_ctx, s, bounces, jitter=jitter)
    ground = np.all(np.isclose(L, rho * sky if bounces else 0.0, rtol=1e-6, atol=1e-7), axis=-1)
    up = np.all(np.isclose(L, sky, rtol=1e-6), axis=-1)
    assert ground.sum() > 100 and up.sum() > 50
    assert np.all(ground | up), f"{impl}: {np.sum(~(ground | up))} pixels are neither"


@on_both_backends
def test_seeds_give_reproducible_frames(gl_ctx):
    """The same seed and frame give the identical image (bit for bit, twice in one process);
    another seed or another frame gives another (most pixels differ: 1 spp of noise)."""
    s = furnace(0.5, 0.0, extra="""
[[lights]]
kind = "point"
position = [0.0, 0.6, 0.0]
intensity = [1.0, 1.0, 1.0]
""")
    one = lambda seed, frame: render_gl(gl_ctx, s, W, H, bounces=3, seed=seed, frame=frame)[1]["radiance"]
    a, b = one(5, 0), one(5, 0)
    assert np.array_equal(a, b)
    for other in (one(6, 0), one(5, 1)):
        assert np.mean(np.any(other != a, axis=-1)) > 0.5
    o1, o2 = pathtrace(s, W, H, 3, 5), pathtrace(s, W, H, 3, 5)
    assert np.array_equal(o1["radiance"], o2["radiance"])


LIT_BOX_LIGHT = """
[[lights]]
kind = "quad"
corner = [-0.4, 0.98, -0.4]
edge1 = [0.8, 0.0, 0.0]
edge2 = [0.0, 0.0, 0.8]
radiance = [{le}, {le}, {le}]
"""


@on_both_backends
def test_energy_never_gained_in_a_lit_box(gl_ctx):
    """A closed box of Lambert albedo a < 1 (walls and objects), lit by a quad light of
    radiance Le under its ceiling. Whatever the geometry, no surface other than the light can
    reach a Le: a surface reflects a times a cosine-weighted mean of what arrives, which is
    Le from the light and at most the maximum M over surfaces from the rest, so
    M <= a max(Le, M), hence M <= a Le. Converged (64 spp, 8 bounces): every pixel not on the
    light stays below a Le (noise at 64 spp is ~10% of a pixel's value, far inside the bound:
    the brightest wall pixels converge to ~0.2 Le). And energy only adds up: with the same
    seed, a path of B + 1 events repeats the first B, so radiance never drops as bounces grow
    (per pixel, up to float32 rounding, 1e-6 relative)."""
    a, le = 0.7, 10.0
    s = furnace(a, 0.0, extra=LIT_BOX_LIGHT.format(a=a, le=le))
    r, gl = render_gl(gl_ctx, s, W, H, bounces=8, spp=64, jitter=True, seed=2)
    L = gl["radiance"][..., :3]
    lamp = np.asarray(r.pipeline.read("object_id"))[..., 0] == len(s.objects)
    assert (~lamp).sum() > 400
    assert L[~lamp].max() < a * le, f"a pixel reaches {L[~lamp].max():.3f} > a Le = {a * le}"
    prev = None
    for b in range(0, 6):
        Lb = render_gl(gl_ctx, s, W, H, bounces=b, seed=4)[1]["radiance"][..., :3].astype(np.float64)
        if prev is not None:
            assert np.all(Lb >= prev * (1 - 1e-6) - 1e-7), f"radiance dropped from {b - 1} to {b} bounces"
        prev = Lb


def test_white_furnace_with_glossy_objects_loses_energy(gl_ctx):
    """The furnace with white walls (albedo 1, emission E) and glossy objects inside that also
    emit E: a half metal (metallic 0.5, roughness 0.4), a rough metal (0.5), a mirror metal.
    Their directional albedo is <= 1 (test_brdf_white_furnace), so each scattering event
    returns at most what arrives: radiance <= E (bounces + 1) everywhere, and single-scattering
    GGX loses some, so the objects fall strictly below. Converged at 128 spp: the image mean and
    each object's mean within the bound; per pixel 5% above it for noise (glossy sample weights
    exceed 1 at times: at 32 spp a rough-metal pixel reached +9%, at 256 spp +0.8%)."""
    B, E = 3, 1.0
    mats = """
[materials.half]
albedo = [1.0, 1.0, 1.0]
roughness = 0.4
metallic = 0.5
emission = [1.0, 1.0, 1.0]
[materials.metal]
albedo = [1.0, 1.0, 1.0]
roughness = 0.5
metallic = 1.0
emission = [1.0, 1.0, 1.0]
[materials.mirror]
albedo = [1.0, 1.0, 1.0]
roughness = 0.0
metallic = 1.0
emission = [1.0, 1.0, 1.0]
"""
    s = furnace(1.0, E, inner="half", extra=mats)
    objs = list(s.objects)
    objs[7] = dataclasses.replace(objs[7], material="metal")
    objs[8] = dataclasses.replace(objs[8], material="mirror")
    s = dataclasses.replace(s, objects=tuple(objs))
    _, gl = render_gl(gl_ctx, s, W, H, bounces=B, spp=128, jitter=True, seed=9)
    L = gl["radiance"][..., :3]
    bound = E * (B + 1)
    assert L.mean() <= bound * (1 + 1e-6), f"image mean {L.mean():.4f} > {bound}"
    for i in np.unique(gl["object_id"]).astype(int):
        mean = L[gl["object_id"] == i].mean()
        assert mean <= bound * (1 + 1e-6), f"object {i}: mean {mean:.4f} > {bound}"
    assert L.max() <= bound * 1.05, f"a pixel reaches {L.max():.4f}"
    glossy = np.isin(gl["object_id"], [6, 7])
    assert glossy.sum() > 30 and L[glossy].mean() < 0.99 * bound


# --- the BRDF itself (oracle/lib/brdf.py), white furnace and reciprocity ------------------

MATERIALS = [  # albedo 1 throughout: the white furnace of the BRDF
    ("01-lambert", dict(roughness=1.0, metallic=0.0, specular=0.0)),
    ("02-plastic-rough", dict(roughness=1.0, metallic=0.0, specular=0.04)),
    ("03-plastic-0.3", dict(roughness=0.3, metallic=0.0, specular=0.04)),
    ("04-plastic-0.15-f0.5", dict(roughness=0.15, metallic=0.0, specular=0.5)),
    ("05-metal-0.5", dict(roughness=0.5, metallic=1.0, specular=0.04)),
    ("06-metal-0.2", dict(roughness=0.2, metallic=1.0, specular=0.04)),
    ("07-half-metal-0.4", dict(roughness=0.4, metallic=0.5, specular=0.04)),
]


def _grid(theta_edges, n_phi):
    """Midpoint cells of the upper hemisphere between the given polar edges: unit directions
    (N, 3) and their solid angles (N,)."""
    th = 0.5 * (theta_edges[1:] + theta_edges[:-1])
    ph = (np.arange(n_phi) + 0.5) * 2 * np.pi / n_phi
    T, P = np.meshgrid(th, ph, indexing="ij")
    d = np.stack([np.sin(T) * np.cos(P), np.sin(T) * np.sin(P), np.cos(T)], axis=-1).reshape(-1, 3)
    return d, (np.sin(T) * np.diff(theta_edges)[:, None] * (2 * np.pi / n_phi)).ravel()


@functools.lru_cache(maxsize=None)
def _albedo_cached(items: tuple, cos_o: float) -> tuple[float, float]:
    params = dict(items)
    # Matte part over wi: smooth, a uniform 128 x 256 grid.
    wi, dw = _grid(np.linspace(0.0, np.pi / 2, 129), 256)
    N = len(wi)
    s, n = Surfaces.uniform(N, **params), np.tile([0.0, 0.0, 1.0], (N, 1))
    wo = np.tile([np.sqrt(1 - cos_o ** 2), 0.0, cos_o], (N, 1))
    fm, _ = brdf_eval(s, n, wo, wi)
    matte = float((fm[:, 0] * wi[:, 2] * dw).sum())
    # Glossy part over the half vector h (wi = reflect(-wo, h), dwi = 4 (wo.h) dh), whose GGX
    # lobe has the same width alpha at every view angle; polar cells spaced like GGX itself.
    a = max(params["roughness"] ** 2, 1e-3)
    u = np.linspace(0.0, 1.0, 257)
    th = np.arctan(a * np.sqrt(u / np.maximum(1.0 - u, 1e-300)))
    th[-1] = np.pi / 2
    h, dh = _grid(th, 256)
    N = len(h)
    s, n = Surfaces.uniform(N, **params), np.tile([0.0, 0.0, 1.0], (N, 1))
    wo = np.tile([np.sqrt(1 - cos_o ** 2), 0.0, cos_o], (N, 1))
    woh = np.einsum("ij,ij->i", wo, h)
    wi = 2.0 * woh[:, None] * h - wo
    _, fg = brdf_eval(s, n, wo, wi)
    glossy = float((fg[:, 0] * np.maximum(wi[:, 2], 0.0) * 4.0 * woh * dh).sum())
    return matte, glossy


def _albedo(params, cos_o):
    """Directional albedo (red channel) int f(wi, wo) cos_i dwi by quadrature: (matte, glossy).
    Accurate to 1e-2 (measured against 3x finer grids: <= 5e-3, worst at grazing)."""
    return _albedo_cached(tuple(sorted(params.items())), float(cos_o))


COS_O = (1.0, 0.7, 0.3, 0.08)


def _sample_mean(params, cos_o, N, seed):
    """Mean and standard error of the oracle sampler's weight f cos / pdf (red channel)."""
    rng = np.random.default_rng(seed)
    s, n = Surfaces.uniform(N, **params), np.tile([0.0, 0.0, 1.0], (N, 1))
    wo = np.tile([np.sqrt(1 - cos_o ** 2), 0.0, cos_o], (N, 1))
    bs = brdf_sample(s, n, wo, rng.random((N, 4)), glossy_lobe_probability(s, n, wo))
    w = (bs.weight_matte + bs.weight_glossy)[:, 0]
    return w.mean(), w.std() / np.sqrt(N), bs


@pytest.mark.parametrize("case,params", MATERIALS, ids=[c[0] for c in MATERIALS])
def test_brdf_sampling_matches_its_value(case, params):
    """The sampler's mean weight E[f cos / pdf] equals the quadrature of f cos: the density the
    weights divide by is the density the directions are drawn from, lobe choice included.
    2^15 samples; tolerance 4 standard errors + the quadrature's 1e-2."""
    for cos_o in COS_O:
        total = sum(_albedo(params, cos_o))
        mean, se, _ = _sample_mean(params, cos_o, 2 ** 15, 3)
        assert abs(mean - total) <= 4 * se + 1e-2, f"{case} cos_o={cos_o}: sampled {mean:.4f} vs {total:.4f}"


CONSERVING = [c for c in MATERIALS if not c[0].startswith(("03-", "04-"))]


@pytest.mark.parametrize("case,params", CONSERVING, ids=[c[0] for c in CONSERVING])
def test_brdf_white_furnace(case, params):
    """The white furnace of the BRDF: for albedo 1 the directional albedo stays <= 1 at every
    view angle (energy is never created); tolerance the quadrature's 1e-2. Lambert is pure
    Lambert: exactly 1 at every angle (F = 0 without a specular lobe; 1e-3)."""
    for cos_o in COS_O:
        total = sum(_albedo(params, cos_o))
        assert total <= 1.0 + 1e-2, f"{case}: directional albedo {total:.4f} at cos_o = {cos_o}"
        if params["specular"] == 0.0 and params["metallic"] == 0.0:
            assert abs(total - 1.0) <= 1e-3


# eq. 3 with F(h.wo) inside (1 - F)^2 reflected up to 1.24x the incident light for these
# materials at grazing view; the matte factor is now (1 - F(n.wi))(1 - F(n.wo)) (brdf.glsl).
@pytest.mark.parametrize("roughness", [0.3, 0.15])
def test_brdf_white_furnace_smooth_plastic(roughness):
    params = dict(roughness=roughness, metallic=0.0, specular=0.04)
    worst = max(sum(_albedo(params, c)) for c in COS_O)
    assert worst <= 1.0 + 1e-2, f"directional albedo up to {worst:.4f}"


def test_brdf_mirror_reflects_fresnel():
    """Roughness 0 is a perfect mirror. A metal (no matte lobe: p_glossy = 1) returns exactly
    F(n.wo) along reflect(-wo, n), every sample. A mirror-coated dielectric mixes the delta lobe
    (weight F / p_glossy when picked) and the matte lobe: its mean weight is F(n.wo) plus the
    matte lobe's quadrature (2^16 samples, 4 standard errors + 1e-3). The delta lobe has no
    value for any chosen direction (f_glossy = 0 in evaluation, so NEE adds nothing through it)."""
    cos_o = 0.6
    for params in (dict(roughness=0.0, metallic=1.0, albedo=(0.9, 0.6, 0.3)),
                   dict(roughness=0.0, metallic=0.0, specular=0.04, albedo=(0.5, 0.5, 0.5))):
        mean, se, bs = _sample_mean(params, cos_o, 2 ** 16, 5)
        f0 = params["albedo"][0] if params["metallic"] else params["specular"]
        F = f0 + (1 - f0) * (1 - cos_o) ** 5
        pg = 1.0 if params["metallic"] else None
        assert bs.delta.any() and np.allclose(bs.wi[bs.delta], [-0.8, 0.0, cos_o])
        if pg == 1.0:
            assert bs.delta.all() and np.allclose(bs.weight_glossy[:, 0], F)
        else:
            matte, glossy = _albedo(params, cos_o)
            assert glossy == 0.0
            assert abs(mean - (F + matte)) <= 4 * se + 1e-3, (mean, F + matte)
        N = len(bs.wi)
        s, n = Surfaces.uniform(N, **params), np.tile([0.0, 0.0, 1.0], (N, 1))
        _, fg = brdf_eval(s, n, np.tile([0.8, 0.0, cos_o], (N, 1)), bs.wi)
        assert np.all(fg == 0.0)


def test_brdf_reciprocity():
    """f(wi, wo) = f(wo, wi) for random pairs of directions and random materials: Schlick's F
    depends on h.wo = h.wi, D on n.h, and G = G1(wi) G1(wo) is symmetric. 1e-12 relative."""
    rng = np.random.default_rng(11)
    N = 20000

    def hemi():
        v = rng.normal(size=(N, 3))
        v[:, 2] = np.abs(v[:, 2]) + 1e-3
        return v / np.linalg.norm(v, axis=1, keepdims=True)

    s = Surfaces(rng.random((N, 3)), 0.05 + 0.95 * rng.random(N), rng.random(N), rng.random(N) * 0.2, np.zeros((N, 3)))
    n = np.tile([0.0, 0.0, 1.0], (N, 1))
    a, b = hemi(), hemi()
    f_ab = sum(brdf_eval(s, n, a, b))
    f_ba = sum(brdf_eval(s, n, b, a))
    assert np.allclose(f_ab, f_ba, rtol=1e-12, atol=0.0)
    # The mixture pdf is not symmetric (it depends on wo through p_glossy), but it is a density:
    pg = glossy_lobe_probability(s, n, a)
    assert np.all(brdf_pdf(s, n, a, b, pg) >= 0.0)


@pytest.mark.parametrize("case,params", MATERIALS, ids=[c[0] for c in MATERIALS])
def test_sphere_under_uniform_sky_converges_to_directional_albedo(gl_ctx, case, params):
    """A sphere alone under a uniform sky L (convex: it sees only the sky), 1 bounce, converged
    (jittered, 64 spp): each pixel shows L rho(n.wo), rho the directional albedo computed by
    quadrature from the BRDF's value alone (no sampling). The GL's sampling weights must average
    to it: the mean over the sphere's inner pixels within 1.5% (64 spp x ~200 pixels, glossy
    weights vary by up to ~2x: ~0.5% standard error), where rho is interpolated from 9 angles
    (error < 0.3% for the smooth albedo curves here, plus the quadrature's 1e-2 at worst)."""
    mat = "\n".join(f"{k} = {v}" for k, v in params.items())
    s = scene_from_toml(f"""
[camera]
position = [0.0, 0.0, 3.0]
look_at = [0.0, 0.0, 0.0]
fov_y = 40.0
[environment]
radiance = [1.0, 1.0, 1.0]
[materials.m]
albedo = [1.0, 1.0, 1.0]
{mat}
[[objects]]
shape = "sphere"
center = [0.0, 0.0, 0.0]
radius = 0.9
material = "m"
""")
    w, h = 48, 27
    _, gl = render_gl(gl_ctx, s, w, h, bounces=1, spp=64, jitter=True, seed=1)
    # Inner pixels: the whole pixel footprint on the sphere, away from the silhouette.
    n = gl["normal"][..., :3]
    pos = gl["position"][..., :3]
    wo = np.asarray(s.camera.position) - pos
    wo /= np.maximum(np.linalg.norm(wo, axis=-1, keepdims=True), 1e-9)
    cos_o = np.einsum("ijk,ijk->ij", n, wo)
    inner = (gl["object_id"] == 0) & (cos_o > 0.2)
    assert inner.sum() > 150
    grid = np.linspace(0.2, 1.0, 9)
    rho = np.array([sum(_albedo(params, c)) for c in grid])
    expect = np.interp(cos_o[inner], grid, rho)
    got = gl["radiance"][inner, 0]
    assert abs(got.mean() / expect.mean() - 1.0) <= 0.015, f"{case}: {got.mean():.4f} vs {expect.mean():.4f}"
