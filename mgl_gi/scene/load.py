"""Reads a TOML scene file into the scene model, checking every key.

Every problem is one SceneError line: the file, the key (dotted, with array
indices, e.g. `objects[2].radius`), what was expected and what was found.
"""
from __future__ import annotations

import math
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any, Callable

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib  # type: ignore[no-redef]

from ..errors import SceneError
from . import model as m

REQUIRED = object()
_FLOAT32_MAX = 3.4028234663852886e38


def _fits_f32(x) -> bool:
    """Finite, and still finite once packed into the GPU's float32 buffers (1e300 would become inf)."""
    return math.isfinite(x) and abs(x) <= _FLOAT32_MAX


class _Reader:
    """Typed access to one TOML table, with the file and key path for error messages."""

    def __init__(self, path: Path, table: Any, where: str):
        self.path, self.where = path, where
        if not isinstance(table, dict):
            self.fail("", "a table", table)
        self.table = table
        self.used: set[str] = set()

    def key(self, name: str) -> str:
        return f"{self.where}.{name}" if self.where else name

    def fail(self, name: str, expected: str, found: Any):
        raise SceneError(self.path, self.key(name) if name else self.where, expected, found)

    def _get(self, name, default):
        self.used.add(name)
        if name in self.table:
            return self.table[name], True
        if default is REQUIRED:
            self.fail(name, "a value (required key)", "<missing>")
        return default, False

    def number(self, name, default=REQUIRED, *, minimum=None, positive=False, maximum=None) -> float:
        v, given = self._get(name, default)
        if not given:
            return v
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not _fits_f32(v):
            self.fail(name, "a finite number (|x| <= 3.4e38, the GPU's float32)", v)
        if positive and v <= 0:
            self.fail(name, "a number > 0", v)
        if minimum is not None and v < minimum:
            self.fail(name, f"a number >= {minimum}", v)
        if maximum is not None and v > maximum:
            self.fail(name, f"a number <= {maximum}", v)
        return float(v)

    def integer(self, name, default=REQUIRED, *, minimum=None, maximum=None) -> int:
        v, given = self._get(name, default)
        if not given:
            return v
        if isinstance(v, bool) or not isinstance(v, int):
            self.fail(name, "an integer", v)
        if minimum is not None and v < minimum:
            self.fail(name, f"an integer >= {minimum}", v)
        if maximum is not None and v > maximum:
            self.fail(name, f"an integer <= {maximum}", v)
        return int(v)

    def limited(self, name, default=REQUIRED):
        """A setting with a shared limit (mgl_gi.settings.LIMITS: the CLI and the API check the same)."""
        from ..settings import LIMITS
        v, given = self._get(name, default)
        if not given:
            return v
        limit = LIMITS[name]
        expected = limit.problem(v)
        if expected is not None:
            self.fail(name, expected, v)
        return limit.kind(v)

    def string(self, name, default=REQUIRED, *, choices=None) -> str:
        v, given = self._get(name, default)
        if not given:
            return v
        if not isinstance(v, str):
            self.fail(name, "a string", v)
        if choices is not None and v not in choices:
            self.fail(name, "one of " + ", ".join(choices), v)
        return v

    def vec3(self, name, default=REQUIRED, *, nonnegative=False, nonzero=False) -> m.Vec3:
        v, given = self._get(name, default)
        if not given:
            return v
        ok = (isinstance(v, list) and len(v) == 3 and
              all(isinstance(x, (int, float)) and not isinstance(x, bool) and _fits_f32(x) for x in v))
        if not ok:
            self.fail(name, "an array of 3 finite numbers (|x| <= 3.4e38, the GPU's float32)", v)
        if nonnegative and min(v) < 0:
            self.fail(name, "3 numbers >= 0", v)
        if nonzero and all(x == 0 for x in v):
            self.fail(name, "a non-zero vector", v)
        return (float(v[0]), float(v[1]), float(v[2]))

    def table_list(self, name) -> list["_Reader"]:
        v, given = self._get(name, [])
        if not given:
            return []
        if not isinstance(v, list):
            self.fail(name, "an array of tables ([[%s]])" % name, v)
        return [_Reader(self.path, t, f"{self.key(name)}[{i}]") for i, t in enumerate(v)]

    def sub(self, name) -> "_Reader":
        v, _ = self._get(name, {})
        return _Reader(self.path, v, self.key(name))

    def done(self):
        """Rejects keys the format does not know (a typo must not be silently ignored)."""
        for k in self.table:
            if k not in self.used:
                self.fail(k, "a known key (unknown key; check its spelling)", k)


def file_problem(path: Path) -> str | None:
    """Why `path` is not a readable file ('<no such file>', '<File name too long>' ...), or None.
    Path.is_file() raises for some errors (a name longer than the file system allows)."""
    try:
        if Path(path).is_file():
            return None
        return "<a folder>" if Path(path).is_dir() else "<no such file>"
    except OSError as e:
        return f"<{e.strerror or type(e).__name__}>"


def _render(r: _Reader) -> m.RenderSettings:
    d = m.RenderSettings()
    out = m.RenderSettings(
        width=r.limited("width", d.width),
        height=r.limited("height", d.height),
        spp=r.limited("spp", d.spp),
        bounces=r.limited("bounces", d.bounces),
        seed=r.limited("seed", d.seed))
    r.done()
    return out


def _camera(r: _Reader) -> m.Camera:
    d = m.Camera()
    position = r.vec3("position", d.position)
    look_at = r.vec3("look_at", d.look_at)
    up = r.vec3("up", d.up, nonzero=True)
    fov_y = r.number("fov_y", d.fov_y, positive=True)
    if fov_y >= 180.0:
        r.fail("fov_y", "degrees in (0, 180)", fov_y)
    keys = []
    for k in r.table_list("keys"):
        keys.append(m.CameraKey(k.integer("frame"), k.vec3("position"), k.vec3("look_at")))
        k.done()
        if _same(keys[-1].position, keys[-1].look_at):
            k.fail("look_at", "a point other than position", list(keys[-1].look_at))
    frames = [k.frame for k in keys]
    if len(set(frames)) != len(frames):
        r.fail("keys", "distinct frame numbers", frames)
    r.done()
    if _same(position, look_at):
        r.fail("look_at", "a point other than position", list(look_at))
    return m.Camera(position, look_at, up, fov_y, tuple(sorted(keys, key=lambda k: k.frame)))


def _same(a, b) -> bool:
    return all(abs(x - y) < 1e-12 for x, y in zip(a, b))


def _material(r: _Reader, name: str) -> m.Material:
    d = m.Material(name)
    out = m.Material(
        name=name,
        albedo=r.vec3("albedo", d.albedo, nonnegative=True),
        roughness=r.number("roughness", d.roughness, minimum=0.0, maximum=1.0),
        metallic=r.number("metallic", d.metallic, minimum=0.0, maximum=1.0),
        specular=r.number("specular", d.specular, minimum=0.0, maximum=1.0),
        emission=r.vec3("emission", d.emission, nonnegative=True))
    r.done()
    if max(out.albedo) > 1.0:
        r.fail("albedo", "values in [0, 1] (an albedo above 1 creates energy)", list(out.albedo))
    return out


def _velocity(r: _Reader) -> m.Vec3:
    return r.vec3("velocity", (0.0, 0.0, 0.0))


_SHAPES = ("sphere", "box", "plane", "quad", "torus", "mandelbulb", "mesh")


def _object(r: _Reader, materials: dict, base: Path, default_material: str | None) -> m.SceneObject:
    shape = r.string("shape", choices=_SHAPES)
    if shape == "mesh":
        mat = r.string("material", default_material or "")
    else:
        mat = r.string("material")
    if shape != "mesh" or mat:
        if mat not in materials:
            r.fail("material", "the name of a [materials.NAME] table (" + (", ".join(materials) or "none defined") + ")", mat)
    builders: dict[str, Callable[[], m.SceneObject]] = {
        "sphere": lambda: m.Sphere(mat, r.vec3("center"), r.number("radius", positive=True), _velocity(r)),
        "box": lambda: m.Box(mat, r.vec3("center"), _positive_vec(r, "size"), r.number("rotate_y", 0.0), _velocity(r)),
        "plane": lambda: m.Plane(mat, r.vec3("point"), r.vec3("normal", nonzero=True), _velocity(r)),
        "quad": lambda: _quad(r, mat),
        "torus": lambda: _torus(r, mat),
        "mandelbulb": lambda: m.Mandelbulb(mat, r.vec3("center"), r.number("scale", 1.0, positive=True),
                                           r.number("power", 8.0, minimum=2.0, maximum=16.0),
                                           r.integer("iterations", 8, minimum=1, maximum=64), _velocity(r)),
        "mesh": lambda: _mesh(r, mat, base),
    }
    obj = builders[shape]()
    r.done()
    return obj


def _positive_vec(r: _Reader, name: str) -> m.Vec3:
    v = r.vec3(name)
    if min(v) <= 0:
        r.fail(name, "3 numbers > 0", list(v))
    return v


def _quad(r: _Reader, mat: str) -> m.Quad:
    q = m.Quad(mat, r.vec3("corner"), r.vec3("edge1", nonzero=True), r.vec3("edge2", nonzero=True), _velocity(r))
    if sum(x * x for x in m._cross(q.edge1, q.edge2)) <= 1e-24:
        r.fail("edge2", "an edge not parallel to edge1 (the quad has zero area)", list(q.edge2))
    return q


def _torus(r: _Reader, mat: str) -> m.Torus:
    t = m.Torus(mat, r.vec3("center"), r.number("major", positive=True), r.number("minor", positive=True), _velocity(r))
    if t.minor > t.major:
        r.fail("minor", f"a tube radius <= major ({t.major})", t.minor)
    return t


def _mesh(r: _Reader, mat: str, base: Path) -> m.Mesh:
    data = None
    if "mesh" in r.table:              # a mesh given in code (scene_from_dict): arrays or a trimesh object
        r.used.add("mesh")
        if "file" in r.table:
            r.fail("file", "either file or mesh, not both", r.table["file"])
        data = _mesh_value(r, r.table["mesh"])
        resolved = ""
    else:
        file = r.string("file")
        resolved = (base / file) if not Path(file).is_absolute() else Path(file)
        problem = file_problem(resolved)
        if problem is not None:
            r.fail("file", "an existing mesh file (relative to the scene file's folder)",
                   str(resolved) if problem == "<no such file>" else f"<{resolved}: {problem[1:]}")
        from .mesh import MeshError, load_mesh_file     # trimesh is imported only for scenes with meshes
        try:
            load_mesh_file(resolved)                     # read once here (cached): errors name the key
        except MeshError as e:
            r.fail("file", "a mesh file with triangles (OBJ, PLY, STL, GLB/glTF)", f"<{e}>")
    return m.Mesh(mat, str(resolved), r.vec3("translate", (0.0, 0.0, 0.0)),
                  r.number("scale", 1.0, positive=True), r.number("rotate_y", 0.0), _velocity(r), data)


def _mesh_value(r: _Reader, value):
    """The MeshData of a `mesh` key: mgl_gi.mesh_from_arrays(...) as is, a trimesh object converted."""
    from .mesh import MeshData, MeshError, mesh_data_from_trimesh
    if isinstance(value, MeshData):
        return value
    expected = "a mesh from mgl_gi.mesh_from_arrays(...) or a trimesh.Trimesh / trimesh.Scene (in scene_from_dict)"
    if type(value).__module__.startswith("trimesh"):
        try:
            return mesh_data_from_trimesh(value, f"{r.key('mesh')}")
        except MeshError as e:
            r.fail("mesh", expected, f"<{e}>")
    r.fail("mesh", expected, f"<{type(value).__name__}>")


_LIGHTS = ("quad", "point", "sun")


def _light(r: _Reader) -> m.Light:
    kind = r.string("kind", choices=_LIGHTS)
    if kind == "quad":
        q = m.QuadLight(r.vec3("corner"), r.vec3("edge1", nonzero=True), r.vec3("edge2", nonzero=True),
                        r.vec3("radiance", nonnegative=True))
        if q.area <= 1e-12:
            r.fail("edge2", "an edge not parallel to edge1 (the light has zero area)", list(q.edge2))
        out: m.Light = q
    elif kind == "point":
        out = m.PointLight(r.vec3("position"), r.vec3("intensity", nonnegative=True))
    else:
        out = m.SunLight(r.vec3("direction", nonzero=True), r.vec3("irradiance", nonnegative=True),
                         r.number("angle", 0.0, minimum=0.0, maximum=90.0))
    r.done()
    return out


def parse_scene(data: dict, path: Path, base: Path | None = None) -> m.Scene:
    """Builds a Scene from already-parsed TOML data; `path` is used for messages, `base` (else
    the folder of `path`) for relative mesh files."""
    top = _Reader(path, data, "")
    render = _render(top.sub("render"))
    camera = _camera(top.sub("camera"))
    env_r = top.sub("environment")
    environment = m.Environment(env_r.vec3("radiance", (0.0, 0.0, 0.0), nonnegative=True))
    env_r.done()
    mats_r = top.sub("materials")
    materials = {}
    for name in list(mats_r.table):
        mats_r.used.add(name)
        materials[name] = _material(_Reader(path, mats_r.table[name], f"materials.{name}"), name)
    options = top.sub("options")
    glossy_threshold = options.number("glossy_threshold", 0.5, minimum=0.0, maximum=1.0)
    options.done()
    objects = tuple(_object(o, materials, base if base is not None else path.parent, None)
                    for o in top.table_list("objects"))
    lights = tuple(_light(lr) for lr in top.table_list("lights"))
    top.done()
    return m.Scene(render, camera, environment, materials, objects, lights, glossy_threshold, path)


def load_scene(path: "str | os.PathLike[str]") -> m.Scene:
    """Loads and validates a TOML scene file (DESIGN.md's format). Raises SceneError with one clear line."""
    path = Path(path)
    problem = file_problem(path)
    if problem is not None:
        raise SceneError(path, "<file>", "an existing scene file", problem)
    try:
        with open(path, "rb") as f:
            data = tomllib.load(f)
    except tomllib.TOMLDecodeError as e:
        raise SceneError(path, "<toml>", "valid TOML", f"<{e}>") from None
    except (OSError, UnicodeDecodeError) as e:
        raise SceneError(path, "<file>", "a readable UTF-8 file", f"<{e}>") from None
    return parse_scene(data, path)


DICT_LABEL = "<dict>"


def scene_from_dict(data: "Mapping[str, Any]", base_dir: "str | os.PathLike[str] | None" = None) -> m.Scene:
    """A Scene from a dict in the scene file's schema (docs/scene-format.md), checked exactly
    as a file is, with the same one-line SceneError naming the key ("<dict>: objects[0].radius:
    expected a number > 0, found -1"). Python's types are welcome where TOML has its own:
    tuples and NumPy arrays for arrays, NumPy numbers for numbers. One key more than a file
    can hold: a mesh object may give `mesh` (mgl_gi.mesh_from_arrays(...), a trimesh.Trimesh
    or trimesh.Scene) instead of `file`. Relative mesh files are found from `base_dir`
    (default: the current folder). The scene's `path` is None."""
    if not isinstance(data, Mapping):
        raise SceneError(DICT_LABEL, "<scene>", "a dict in the scene file's schema", f"<{type(data).__name__}>")
    plain = _plain(data, "")
    scene = parse_scene(plain, Path(DICT_LABEL), Path(base_dir) if base_dir is not None else Path.cwd())
    from dataclasses import replace
    return replace(scene, path=None)


def _plain(value, where: str):
    """TOML's types from Python's: dicts with str keys, lists for tuples and arrays, int/float/bool/str."""
    import numpy as np
    if isinstance(value, Mapping):
        out = {}
        for k, v in value.items():
            if not isinstance(k, str):
                raise SceneError(DICT_LABEL, where or "<scene>", "string keys", repr(k))
            out[k] = _plain(v, f"{where}.{k}" if where else k)
        return out
    if isinstance(value, (list, tuple)):
        return [_plain(v, f"{where}[{i}]") for i, v in enumerate(value)]
    if isinstance(value, np.ndarray):
        return [_plain(v, f"{where}[{i}]") for i, v in enumerate(value.tolist())] if value.ndim else value.item()
    if isinstance(value, np.generic):
        return value.item()
    return value


# The largest object index that the half floats of rnlm's history geometry hold exactly
# (rnlm_temporal's history_geometry and rnlm_guide: 11 significant bits; 2049 rounds to 2048).
MAX_EXACT_HALF_INDEX = 2048


def scene_warnings(scene: m.Scene) -> list[str]:
    """What is missing from a scene that renders without error but cannot show anything useful:
    no objects (only the sky shows), or nothing that emits light (the image is black); and a
    scene with more objects than rnlm's history tells apart (indices past MAX_EXACT_HALF_INDEX).
    One line each, naming the file; the CLI prints them, `Renderer` warns with SceneWarning."""
    where = f"{scene.path}: " if scene.path else ""
    out = []
    if not scene.objects:
        out.append(f"{where}the scene has no [[objects]]: only the sky shows")
    # quad lights are objects of their own on the GPU (scene/gpu.py pack_scene), after the file's
    n_objects = len(scene.objects) + sum(isinstance(li, m.QuadLight) for li in scene.lights)
    if n_objects - 1 > MAX_EXACT_HALF_INDEX:
        out.append(f"{where}the scene has {n_objects} objects (its quad lights counted): rnlm's history keeps "
                   f"object indices as half floats, exact up to index {MAX_EXACT_HALF_INDEX}, so past that "
                   "objects whose indices round to the same half float are one object to its tests and may "
                   "take each other's history where they touch on screen (ghosting); svgf and oidn are not "
                   "affected")
    light_power = [max(getattr(li, k)) for li in scene.lights
                   for k in ("radiance", "intensity", "irradiance") if hasattr(li, k)]
    used = {o.material for o in scene.objects}
    emissive = [n for n, mat in scene.materials.items() if n in used and max(mat.emission) > 0]
    if not any(p > 0 for p in light_power) and not emissive and max(scene.environment.radiance) <= 0:
        out.append(f"{where}nothing emits light (no [[lights]] with power, no object with an emissive material, "
                   "environment.radiance is black): the image will be black")
    return out
