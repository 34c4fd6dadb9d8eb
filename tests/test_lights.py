"""Light sampling (glsl/lib/lights.glsl, oracle/lib/lights.py): every emitter a light for NEE.

- GL against the oracle pixel by pixel, for each kind of emitter alone and all together under
  each selection strategy (the rule of tests/test_pathtrace.py: same random numbers, so the same
  paths until float32 and float64 part on a discrete event).
- The oracle's selection draws each light with the very probability it reports for MIS.
- The alias table samples the distribution it was built for.
- Unbiasedness, where per-sample agreement says nothing: NEE (each strategy) against BSDF
  sampling alone (light_selection "none") at many samples, an emissive sphere seen directly and
  through a mirror included (nothing counted twice); a mesh emitter against the same emitter as
  an analytic quad (the oracle has no mesh tracer).
- 1,000 emitters load and render, and the cost per sample does not grow with their number.
"""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from mgl_gi.oracle.lib.lights import importance, select_light, select_pmf
from mgl_gi.oracle.lib.world import build_world
from mgl_gi.oracle.pathtrace import pathtrace
from mgl_gi.passes.pathtrace import Pathtrace
from mgl_gi.scene import model as m
from mgl_gi.scene.features import scene_features
from mgl_gi.scene.gpu import pack_scene
from mgl_gi.scene.light_selection import alias_table, alias_table_pmf, resolve_light_selection

from oracle_support import close_fraction, rel_mean_error, render_gl, scene, scene_from_toml

W, H = 48, 27
REL, ABS = 1e-3, 1e-4
EMITTERS = {"sphere": 4, "box": 5, "quad": 6, "torus": 7}        # object index in emitters.toml
SUN0 = m.SunLight((0.3, 1.0, 0.2), (2.0, 2.0, 2.0), 0.0)
SUN5 = m.SunLight((-0.4, 0.9, 0.3), (1.5, 1.5, 1.5), 5.0)


def emitter_scene(emitters=(), lights=(), sky=None) -> m.Scene:
    """tests/scenes/emitters.toml with only the named emissive objects left emitting (the others
    "dark") and lights from: quad, point (the file's), sun0, sun5."""
    base = scene("emitters")
    objs = list(base.objects)
    for name, i in EMITTERS.items():
        if name not in emitters:
            objs[i] = dataclasses.replace(objs[i], material="dark")
    if "torus" not in emitters:          # the last object; sphere tracing it is the oracle's slowest part
        objs = objs[:EMITTERS["torus"]]
    quad, point = base.lights
    pick = {"quad": quad, "point": point, "sun0": SUN0, "sun5": SUN5}
    s = dataclasses.replace(base, objects=tuple(objs), lights=tuple(pick[k] for k in lights))
    if sky is not None:
        s = dataclasses.replace(s, environment=m.Environment(tuple(sky)))
    return s


def params(mode: str, scene_code: bool = True) -> dict:
    """The pass's parameters: a selection strategy, the specialized (scene_code) or generic variant."""
    return {"pathtrace": Pathtrace.Params(light_selection=mode, scene_code=scene_code)}


def moving(s: m.Scene, *names) -> m.Scene:
    """The scene with the named emitters moving (their light records change from frame to frame:
    the specialized variant reads those from the buffer, tests/test_codegen.py)."""
    objs = list(s.objects)
    for k, name in enumerate(names):
        i = EMITTERS[name]
        objs[i] = dataclasses.replace(objs[i], velocity=(0.03 * (k + 1), 0.01, -0.02))
    return dataclasses.replace(s, objects=tuple(objs))


@dataclasses.dataclass(frozen=True)
class Case:
    id: str
    emitters: tuple = ()
    lights: tuple = ()
    mode: str = "auto"
    bounces: int = 2
    jitter: bool = False
    frac: float = 0.99
    mean: float = 1e-3
    moving: tuple = ()          # emitters that move (rendered at frame 6)


CASES = [
    Case("01-sphere", ("sphere",)),
    Case("02-box", ("box",)),
    Case("03-quad-object", ("quad",)),
    Case("04-quad-light", lights=("quad",)),
    Case("05-torus-bsdf-only", ("torus",)),
    Case("06-sphere-box-quad-b4-jitter", ("sphere", "box", "quad"), bounces=4, jitter=True),
    Case("07-all-importance", tuple(EMITTERS), ("quad", "point", "sun0", "sun5"), "importance", 3),
    Case("08-all-power", tuple(EMITTERS), ("quad", "point", "sun0", "sun5"), "power", 3),
    Case("09-all-uniform", tuple(EMITTERS), ("quad", "point", "sun0", "sun5"), "uniform", 3),
    Case("10-all-none", tuple(EMITTERS), ("quad", "point", "sun0", "sun5"), "none", 3),
    Case("11-all-importance-b4-jitter", tuple(EMITTERS), ("quad", "point", "sun5"), "importance", 4, True),
    Case("12-moving-sphere-box-importance", ("sphere", "box", "quad"), ("point",), "importance", 3,
         moving=("sphere", "box")),
    Case("13-moving-box-uniform", ("box",), (), "uniform", 2, moving=("box",)),
]


@pytest.mark.parametrize("variant", ["scene_code", "generic"])
@pytest.mark.parametrize("c", CASES, ids=[c.id for c in CASES])
def test_gl_matches_oracle_per_pixel(gl_ctx, c, variant):
    """The rule of tests/test_pathtrace.py: a pixel agrees when every channel is within
    1e-3 relative + 1e-4; 99% of the pixels must (measured >= 99.9%, 100% for radiance: paths
    part only where float32 and float64 disagree on a discrete event, e.g. which box face or
    which light a number picks right at a boundary), and the image means of radiance, diffuse and
    specular within 1e-3 (measured <= 1e-5). Both variants of the pass (the scene's generated
    code and tables, the generic buffers); moving emitters at frame 6."""
    s = moving(emitter_scene(c.emitters, c.lights), *c.moving)
    frame = 6 if c.moving else 0
    _, gl = render_gl(gl_ctx, s, W, H, bounces=c.bounces, seed=5, jitter=c.jitter, frame=frame,
                      pass_params=params(c.mode, variant == "scene_code"))
    ref = pathtrace(s, W, H, c.bounces, 5, jitter=c.jitter, frame=frame, gbuffer=None if c.jitter else gl,
                    light_selection=c.mode)
    for k in ("radiance", "diffuse", "specular"):
        frac = close_fraction(gl[k][..., :3], ref[k], REL, ABS)
        assert frac >= c.frac, f"{c.id}: {k} agrees on {frac:.4f} of the pixels"
        assert rel_mean_error(gl[k][..., :3], ref[k]) <= c.mean, f"{c.id}: {k} means differ"
    assert ref["radiance"].mean() > 1e-3                    # something is lit


def test_defines_compile_only_present_kinds():
    """Each emitter kind's NEE code is compiled only where the scene has one (on llvmpipe a
    branch in the path loop costs all of its sides): the defines follow the emitters."""
    f = scene_features(emitter_scene(("sphere",)))
    assert f.has_sphere_light and not (f.has_box_light or f.has_quad_light or f.has_mesh_light or f.has_sun)
    assert f.num_lights == 1
    f = scene_features(emitter_scene(("box", "quad", "torus"), ("point",)))
    assert f.has_box_light and f.has_quad_light and f.has_point_light and not f.has_sphere_light
    assert f.num_lights == 3                                # the torus (SDF) is not a light
    d = Pathtrace().defines(f, dataclasses.make_dataclass("S", [("jitter", bool)])(False))
    assert d.get("LIGHT_SELECT_IMPORTANCE") == 1


def test_selection_draws_what_it_reports():
    """For MIS the probability of the light NEE picked must be exact: the oracle's selection,
    run on 200,000 uniform numbers at a few points, picks each light with the frequency that
    select_pmf reports (4 binomial standard errors + 1e-4), for each strategy; the importance
    probabilities sum to 1 at every point where any light can contribute."""
    s = emitter_scene(tuple(EMITTERS), ("quad", "point", "sun0", "sun5"))
    rng = np.random.default_rng(2)
    pts = np.array([[0.0, 0.0, 0.3], [-1.0, 1.0, 0.3], [0.3, 1.85, -0.3], [1.2, 0.001, 1.0]])
    nrm = np.array([[0.0, 1.0, 0.0], [0.0, 0.6, 0.8], [0.0, -1.0, 0.0], [0.0, 1.0, 0.0]])
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    N = 200_000
    for mode in ("uniform", "power", "importance"):
        world = build_world(s, light_selection=mode)
        L = len(world.lights)
        for p, n in zip(pts, nrm):
            P, Nn = np.tile(p, (N, 1)), np.tile(n, (N, 1))
            li, pmf = select_light(world, rng.random(N), rng.random(N), P, Nn)
            expect = np.array([select_pmf(world, np.array([k]), p[None], n[None])[0] for k in range(L)])
            if mode == "importance":
                assert abs(expect.sum() - 1.0) < 1e-12
            freq = np.bincount(li[li >= 0], minlength=L) / N
            se = np.sqrt(expect * (1 - expect) / N)
            assert np.all(np.abs(freq - expect) <= 4 * se + 1e-4), (mode, p, freq, expect)
            ok = li >= 0
            assert np.allclose(pmf[ok], expect[li[ok]], rtol=1e-12)


def test_importance_keeps_the_sun_where_it_shines():
    """The trap of uniform selection (the paper room got noisier: its sun was picked half as
    often): per-point importance gives the sun most samples on a floor it lights from 60 degrees
    up, and none to a light the point cannot see (a surface facing away from it)."""
    world = build_world(scene("paper_room"), 10, light_selection="importance")
    assert [lt.kind for lt in world.lights] == ["sun", "box"]
    p = np.array([[1.5, 0.0, -1.5]])                     # the floor, far from the cube
    w = importance(world, p, np.array([[0.0, 1.0, 0.0]]))
    assert w[0, 0] / w.sum() > 0.8
    away = importance(world, p, -np.asarray([world.lights[0].direction]))  # facing away from the sun
    assert away[0, 0] == 0.0 and away[0, 1] > 0.0


def test_alias_table_samples_its_distribution():
    """Walker/Vose: the probability each entry is drawn with (prob and alias combined) equals the
    normalized weights (float32 probabilities: 1e-6); zero weights are never drawn; all-zero
    weights fall back to uniform."""
    rng = np.random.default_rng(0)
    for w in (rng.random(7), rng.random(1000) ** 8, np.array([0.0, 3.0, 0.0, 1.0]), np.array([5.0])):
        pmf, prob, alias = alias_table(w)
        assert np.allclose(pmf, w / w.sum(), rtol=1e-12)
        assert np.allclose(alias_table_pmf(prob, alias), pmf, atol=1e-6)
        assert np.all(alias_table_pmf(prob, alias)[w == 0] <= 1e-7)
    pmf, prob, alias = alias_table(np.zeros(4))
    assert np.allclose(pmf, 0.25) and np.allclose(alias_table_pmf(prob, alias), 0.25)


def _mean_of(gl_ctx, s, mode, spp, seed, bounces=3, w=W, h=H):
    _, gl = render_gl(gl_ctx, s, w, h, bounces=bounces, seed=seed, spp=spp, jitter=True, pass_params=params(mode))
    return gl["radiance"][..., :3]


@pytest.mark.parametrize("mode", ["importance", "power", "uniform"])
def test_nee_is_unbiased_against_bsdf_sampling(gl_ctx, mode):
    """Every emitter of the analytic kinds (no delta lights: BSDF sampling alone must be able to
    find all of them), seen directly and through the mirror: NEE + MIS at 256 spp against BSDF
    sampling alone at 1024 spp (a different estimator of the same integral). A light counted
    twice (an MIS weight of 1 on both sides) adds 10-60% to the lit pixels; a lost selection
    probability scales them by it (both measured: +10-20% on the image mean). Tolerance: the
    image mean within 1.5% (measured <= 0.35% over two seeds: the BSDF-only estimate's own
    noise dominates), 8x8 blocks within 6% (measured <= 1.5%)."""
    s = emitter_scene(("sphere", "box", "quad", "torus"), sky=(0.05, 0.06, 0.08))
    nee = _mean_of(gl_ctx, s, mode, 256, seed=3)
    bsdf = _mean_of(gl_ctx, s, "none", 1024, seed=4)
    assert rel_mean_error(nee, bsdf) <= 0.015, (nee.mean(), bsdf.mean())
    blocks = lambda a: a[:24, :48].reshape(3, 8, 6, 8, 3).mean(axis=(1, 3, 4))
    rel = np.abs(blocks(nee) / blocks(bsdf) - 1.0)
    assert rel.max() <= 0.06, rel.max()


MIRROR = """
[camera]
position = [0.0, 0.8, 3.0]
look_at = [0.0, 0.6, 0.0]
fov_y = 50.0
[materials.floor]
albedo = [0.6, 0.6, 0.6]
specular = 0.0
[materials.mirror]
albedo = [0.95, 0.95, 0.95]
roughness = 0.0
metallic = 1.0
[materials.lamp]
albedo = [0.0, 0.0, 0.0]
specular = 0.0
emission = [8.0, 6.0, 4.0]
[[objects]]
shape = "plane"
point = [0.0, 0.0, 0.0]
normal = [0.0, 1.0, 0.0]
material = "floor"
[[objects]]
shape = "quad"
corner = [-1.5, 0.0, -1.0]
edge1 = [3.0, 0.0, 0.0]
edge2 = [0.0, 2.0, 0.0]
material = "mirror"
[[objects]]
shape = "sphere"
center = [0.5, 0.6, 0.3]
radius = 0.25
material = "lamp"
"""


def test_sphere_through_a_mirror_is_not_counted_twice(gl_ctx):
    """A small emissive sphere in front of a mirror (a delta lobe: NEE through it gives nothing,
    a BSDF ray off it keeps weight 1) over a diffuse floor, lit by the sphere alone. The floor
    sees the sphere directly (NEE + MIS) and in the mirror (BSDF only), and the camera sees it
    both ways. Against BSDF sampling alone at 4x the samples: image mean within 2% and the lower
    half (the floor, lit both ways) within 3% (measured 0.6-1.3% over two seeds, the BSDF-only
    estimate's noise; MIS weights of 1 on BSDF hits, i.e. counting twice, measured +19%)."""
    s = scene_from_toml(MIRROR)
    nee = _mean_of(gl_ctx, s, "auto", 256, seed=5, bounces=3)
    bsdf = _mean_of(gl_ctx, s, "none", 1024, seed=6, bounces=3)
    assert rel_mean_error(nee, bsdf) <= 0.02, (nee.mean(), bsdf.mean())
    lower = slice(H // 2, H)
    assert rel_mean_error(nee[lower], bsdf[lower]) <= 0.03
    assert nee[lower].mean() > 0.01


def _mesh_quad_file(tmp_path, corner, e1, e2):
    import trimesh
    c, e1, e2 = (np.asarray(v, float) for v in (corner, e1, e2))
    verts = np.array([c, c + e1, c + e1 + e2, c + e2])
    path = tmp_path / "quad.ply"
    trimesh.Trimesh(verts, np.array([[0, 1, 2], [0, 2, 3]]), process=False).export(path)   # normal e1 x e2
    return str(path)


def test_mesh_emitter_matches_the_same_analytic_quad(gl_ctx, tmp_path):
    """The oracle traces no meshes, so the mesh emitter is checked against an emitter that is
    checked: the scene's emissive quad made of two triangles of a mesh (sampled by area through
    its alias table, MIS against its own density) against the analytic quad (per pixel against
    the oracle above). Same image in expectation: at 256 spp, the image means within 1%
    (measured 0.1-0.2% over two seeds) and 8x8 blocks within 5% (measured <= 3%); and the mesh's
    NEE against its BSDF-only estimate within 2% (measured <= 0.25%; counting twice fails it)."""
    base = emitter_scene(("quad",))
    q = base.objects[EMITTERS["quad"]]
    mesh = m.Mesh("glow_quad", _mesh_quad_file(tmp_path, q.corner, q.edge1, q.edge2))
    objs = list(base.objects)
    objs[EMITTERS["quad"]] = mesh
    with_mesh = dataclasses.replace(base, objects=tuple(objs))
    f = scene_features(with_mesh)
    assert f.has_mesh_light and not f.has_quad_light
    packed = pack_scene(with_mesh)
    assert packed.emitter_triangles is not None and len(packed.emitter_triangles) == 2
    a = _mean_of(gl_ctx, base, "auto", 256, seed=7)
    b = _mean_of(gl_ctx, with_mesh, "auto", 256, seed=8)
    assert rel_mean_error(b, a) <= 0.01, (a.mean(), b.mean())
    blocks = lambda x: x[:24, :48].reshape(3, 8, 6, 8, 3).mean(axis=(1, 3, 4))
    assert np.abs(blocks(b) / np.maximum(blocks(a), 1e-4) - 1.0).max() <= 0.05
    c = _mean_of(gl_ctx, with_mesh, "none", 1024, seed=9)
    assert rel_mean_error(b, c) <= 0.02


def _many_lights(n: int, emitters: bool) -> m.Scene:
    """A floor with n small lights above it on a grid: point lights, or emissive spheres."""
    rng = np.random.default_rng(n)
    side = int(np.ceil(np.sqrt(n)))
    text = """
[camera]
position = [0.0, 2.5, 3.5]
look_at = [0.0, 0.0, 0.0]
fov_y = 50.0
[materials.floor]
albedo = [0.7, 0.7, 0.7]
specular = 0.0
[materials.lamp]
albedo = [0.0, 0.0, 0.0]
specular = 0.0
emission = [20.0, 15.0, 10.0]
[[objects]]
shape = "plane"
point = [0.0, 0.0, 0.0]
normal = [0.0, 1.0, 0.0]
material = "floor"
"""
    for k in range(n):
        x, z = (k % side) / side * 4 - 2, (k // side) / side * 4 - 2
        y = 0.3 + 0.5 * rng.random()
        if emitters:
            text += f'[[objects]]\nshape = "sphere"\ncenter = [{x}, {y}, {z}]\nradius = 0.01\nmaterial = "lamp"\n'
        else:
            text += f'[[lights]]\nkind = "point"\nposition = [{x}, {y}, {z}]\nintensity = [0.02, 0.02, 0.02]\n'
    return scene_from_toml(text)


def test_a_thousand_emitters_load_and_render(gl_ctx):
    """1,000 emissive spheres: loaded, packed (light selection by a power alias table: O(1) per
    sample) and rendered to a finite, lit image."""
    s = _many_lights(1000, emitters=True)
    f = scene_features(s)
    assert f.num_lights == 1000 and resolve_light_selection("auto", f.num_lights) == "power"
    assert len(pack_scene(s).light_select) == 1000
    _, gl = render_gl(gl_ctx, s, 32, 18, bounces=2, seed=1)
    assert np.isfinite(gl["radiance"]).all() and gl["radiance"][..., :3].mean() > 0.0


def _pathtrace_ms(gl_ctx, s, mode, rounds=5):
    import mgl_gi
    r = mgl_gi.Renderer(s, width=64, height=36, spp=1, bounces=2, denoise="none", ctx=gl_ctx,
                        pass_params=params(mode))
    r.render(0)
    times = [r.pipeline.render_frame(k + 1).passes["pathtrace"] for k in range(rounds)]
    r.release()
    return float(np.median(times))


def test_cost_per_sample_does_not_grow_with_the_number_of_lights(gl_ctx):
    """Point lights (no geometry: only light sampling differs), 10 against 1,000, with auto
    selection (a power alias table beyond 16 lights): the path-trace pass may grow by at most
    3x (measured 0.5-0.6x: 10 lights use per-point importance, O(n)); per-point importance over
    the 1,000 lights, asserted to be the slow one here, measured 40-75x."""
    few, many = _many_lights(10, emitters=False), _many_lights(1000, emitters=False)
    t_few = min(_pathtrace_ms(gl_ctx, few, "auto") for _ in range(2))
    t_many = min(_pathtrace_ms(gl_ctx, many, "auto") for _ in range(2))
    assert t_many <= 3.0 * t_few, (t_few, t_many)
    t_linear = _pathtrace_ms(gl_ctx, many, "importance", rounds=2)
    assert t_linear > 3.0 * t_few, (t_few, t_linear)
