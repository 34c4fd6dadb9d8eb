"""The scenes the tests build, each once, with its variations as arguments.

Every builder returns a parsed Scene; its `_toml` twin returns the text, for tests that write
a file or edit the text (the stress tests break it on purpose). Shipped scenes (scenes/*.toml)
are loaded, not copied: `paper_room()`.
"""
from __future__ import annotations

from pathlib import Path

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib  # type: ignore[no-redef]

import mgl_gi
from mgl_gi.scene import model as m
from mgl_gi.scene.load import parse_scene

ROOT = Path(__file__).resolve().parent.parent


def from_toml(text: str, name: str = "<inline>") -> m.Scene:
    """A scene written in a test."""
    return parse_scene(tomllib.loads(text), Path(name))


def paper_room() -> m.Scene:
    """The shipped default scene (the paper's study case; a moving camera)."""
    return mgl_gi.load_scene(ROOT / "scenes" / "paper_room.toml")


# The Cornell box (walls, a rotated box, a sphere, a warm quad light under the ceiling),
# still camera. The stress tests edit this text by exact substrings: keep them.
_CORNELL = """
[camera]
position = [0.0, 1.0, 3.9]
look_at = [0.0, 1.0, 0.0]
fov_y = 40.0

[materials.white]
albedo = [0.73, 0.73, 0.73]
specular = 0.0
[materials.red]
albedo = [0.63, 0.065, 0.05]
specular = 0.0
[materials.green]
albedo = [0.14, 0.45, 0.091]
specular = 0.0
[materials.glossy]
albedo = [0.9, 0.9, 0.9]
roughness = 0.2
specular = 0.5

[[objects]]
shape = "quad"
corner = [-1.0, 0.0, -1.0]
edge1 = [0.0, 0.0, 2.0]
edge2 = [2.0, 0.0, 0.0]
material = "white"
[[objects]]
shape = "quad"
corner = [-1.0, 2.0, -1.0]
edge1 = [2.0, 0.0, 0.0]
edge2 = [0.0, 0.0, 2.0]
material = "white"
[[objects]]
shape = "quad"
corner = [-1.0, 0.0, -1.0]
edge1 = [2.0, 0.0, 0.0]
edge2 = [0.0, 2.0, 0.0]
material = "white"
[[objects]]
shape = "quad"
corner = [-1.0, 0.0, -1.0]
edge1 = [0.0, 2.0, 0.0]
edge2 = [0.0, 0.0, 2.0]
material = "red"
[[objects]]
shape = "quad"
corner = [1.0, 0.0, -1.0]
edge1 = [0.0, 0.0, 2.0]
edge2 = [0.0, 2.0, 0.0]
material = "green"
[[objects]]
shape = "box"
center = [-0.33, 0.6, -0.3]
size = [0.6, 1.2, 0.6]
rotate_y = 17.0
material = "white"
[[objects]]
shape = "sphere"
center = [0.35, 0.3, 0.3]
radius = 0.3
material = "glossy"

[[lights]]
kind = "quad"
corner = [-0.25, 1.98, -0.2]
edge1 = [0.5, 0.0, 0.0]
edge2 = [0.0, 0.0, 0.4]
radiance = [17.0, 12.0, 4.0]
"""


def cornell_toml(glossy: bool = False) -> str:
    """The Cornell box; `glossy`: its sphere is glossy (roughness 0.2, specular 0.5), else matte white."""
    return _CORNELL if glossy else _CORNELL.replace('material = "glossy"', 'material = "white"')


def cornell(glossy: bool = False) -> m.Scene:
    return from_toml(cornell_toml(glossy), "<cornell>")


# A closed cube [-1, 1]^3 of six quads, each facing inward (edge1 x edge2 points into the
# room, the side a quad emits to), with a sphere, a rotated box and a torus inside.
_BOX = """
[camera]
position = [0.1, 0.2, 0.7]
look_at = [-0.2, -0.3, -1.0]
fov_y = 70.0

[materials.wall]
albedo = [{a}, {a}, {a}]
specular = 0.0
emission = [{e}, {e}, {e}]

[[objects]]
shape = "quad"
corner = [-1.0, -1.0, -1.0]
edge1 = [0.0, 0.0, 2.0]
edge2 = [2.0, 0.0, 0.0]
material = "wall"
[[objects]]
shape = "quad"
corner = [-1.0, 1.0, -1.0]
edge1 = [2.0, 0.0, 0.0]
edge2 = [0.0, 0.0, 2.0]
material = "wall"
[[objects]]
shape = "quad"
corner = [-1.0, -1.0, -1.0]
edge1 = [2.0, 0.0, 0.0]
edge2 = [0.0, 2.0, 0.0]
material = "wall"
[[objects]]
shape = "quad"
corner = [-1.0, -1.0, 1.0]
edge1 = [0.0, 2.0, 0.0]
edge2 = [2.0, 0.0, 0.0]
material = "wall"
[[objects]]
shape = "quad"
corner = [-1.0, -1.0, -1.0]
edge1 = [0.0, 2.0, 0.0]
edge2 = [0.0, 0.0, 2.0]
material = "wall"
[[objects]]
shape = "quad"
corner = [1.0, -1.0, -1.0]
edge1 = [0.0, 0.0, 2.0]
edge2 = [0.0, 2.0, 0.0]
material = "wall"
[[objects]]
shape = "sphere"
center = [-0.45, -0.55, -0.3]
radius = 0.35
material = "{inner}"
[[objects]]
shape = "box"
center = [0.4, -0.65, -0.25]
size = [0.5, 0.7, 0.4]
rotate_y = 25.0
material = "{inner}"
[[objects]]
shape = "torus"
center = [0.0, 0.35, -0.45]
major = 0.3
minor = 0.1
material = "{inner}"
"""


def furnace(albedo: float, emission: float, inner: str = "wall", extra: str = "") -> m.Scene:
    """The closed cube, every wall of Lambert `albedo` emitting `emission`; the objects inside
    use the material `inner` (define it in `extra`, TOML appended to the scene, like lights)."""
    return from_toml(_BOX.format(a=albedo, e=emission, inner=inner) + extra, "<furnace>")


def _floor_plane(material: str) -> str:
    """TOML: the plane y = 0, facing up."""
    return f"""
[[objects]]
shape = "plane"
point = [0.0, 0.0, 0.0]
normal = [0.0, 1.0, 0.0]
material = "{material}"
"""


def _sphere(center_y: float, radius: float, material: str) -> str:
    """TOML: a sphere above the origin."""
    return f"""
[[objects]]
shape = "sphere"
center = [0.0, {center_y}, 0.0]
radius = {radius}
material = "{material}"
"""


def _quad_light(height: float, radiance: float) -> str:
    """TOML: a 1 m square quad light at `height`, centred over the origin, facing down."""
    return f"""
[[lights]]
kind = "quad"
corner = [-0.5, {height}, -0.5]
edge1 = [1.0, 0.0, 0.0]
edge2 = [0.0, 0.0, 1.0]
radiance = [{radiance}, {radiance}, {radiance}]
"""


_PLANE = """
[camera]
position = [0.0, 1.0, 3.0]
look_at = [0.0, 0.3, 0.0]
fov_y = 50.0

[environment]
radiance = [0.8, 0.9, 1.0]

[materials.ground]
albedo = [0.7, 0.5, 0.3]
specular = 0.0
""" + _floor_plane("ground")


# A ball of the plane's material resting on it (sky_plane(ball=True)).
_BALL = _sphere(0.5, 0.5, "ground")


def sky_plane(ball: bool = False) -> m.Scene:
    """An infinite Lambert plane under a uniform sky, nothing else; `ball`: with a ball
    (radius 0.5) resting on it, which hides a different part of the sky from each point of
    the plane around it."""
    return from_toml(_PLANE + (_BALL if ball else ""), "<sky_plane>")


# A ball hovering 1 m above a floor, seen from above at an angle (tests/test_shadow_stop.py):
# under a sun straight overhead its shadow is the disc x^2 + z^2 < 0.25 exactly. The lights
# are the caller's (sun_overhead, point_light, QUAD_ABOVE).
_HOVERING_BALL = """
[camera]
position = [0.0, 3.0, 2.4]
look_at = [0.0, 0.0, 0.0]
fov_y = 40.0
[environment]
radiance = [0.3, 0.35, 0.4]
[materials.floor]
albedo = [0.6, 0.6, 0.6]
[materials.ball]
albedo = [0.7, 0.3, 0.2]
""" + _floor_plane("floor") + _sphere(1.0, 0.5, "ball")

# A quad light above the hovering ball (an area light: no shadow codes).
QUAD_ABOVE = _quad_light(3.0, 5.0)


def sun_overhead(angle: float = 0.0) -> str:
    """A sun straight overhead (TOML to append to a scene); angle 0: a delta light."""
    return f"""
[[lights]]
kind = "sun"
direction = [0.0, 1.0, 0.0]
irradiance = [3.0, 3.0, 3.0]
angle = {angle}
"""


def point_light(x: float) -> str:
    """A point light 2.5 m up at (x, 0) (TOML to append to a scene)."""
    return f"""
[[lights]]
kind = "point"
position = [{x}, 2.5, 0.0]
intensity = [2.0, 2.0, 2.0]
"""


def hovering_ball(lights: str | None = None) -> m.Scene:
    """The ball above the floor, under `lights` (TOML; default: the delta sun overhead)."""
    return from_toml(_HOVERING_BALL + (sun_overhead(0.0) if lights is None else lights), "<hovering_ball>")


# A glossy sphere on a matte floor under a quad light (the SVGF tests' scene).
_GLOSSY_SCENE = """
[camera]
position = [0.0, 1.0, 3.0]
look_at = [0.0, 0.6, 0.0]
fov_y = 45.0
[materials.floor]
albedo = [0.6, 0.6, 0.6]
[materials.shiny]
albedo = [0.8, 0.3, 0.2]
roughness = 0.3
specular = 0.5
""" + _floor_plane("floor") + _sphere(0.6, 0.6, "shiny") + _quad_light(2.5, 10.0)
_ORBIT = _GLOSSY_SCENE.replace("fov_y = 45.0", """fov_y = 45.0
[[camera.keys]]
frame = 0
position = [0.0, 1.0, 3.0]
look_at = [0.0, 0.6, 0.0]
[[camera.keys]]
frame = 3
position = [0.4, 1.1, 2.9]
look_at = [0.0, 0.6, 0.0]""")


def glossy_sphere(matte: bool = False, orbit: bool = False) -> m.Scene:
    """The sphere on the floor; `matte`: no specular lobe anywhere; `orbit`: the camera moves
    over frames 0..3."""
    text = _ORBIT if orbit else _GLOSSY_SCENE
    if matte:
        text = text.replace("specular = 0.5", "specular = 0.0").replace(
            "albedo = [0.6, 0.6, 0.6]", "albedo = [0.6, 0.6, 0.6]\nspecular = 0.0")
    return from_toml(text, "<glossy_sphere>")


# Meshes on a matte plane in the sun; `objects` is TOML, mesh_object() gives one mesh's.
_MESH_SCENE = """
[render]
width = {w}
height = {h}
bounces = 1
[camera]
position = [0.3, 1.1, 2.6]
look_at = [0.0, 0.45, 0.0]
fov_y = 40.0
[materials.white]
albedo = [0.7, 0.7, 0.7]
specular = 0.0
[[objects]]
shape = "plane"
point = [0.0, 0.0, 0.0]
normal = [0.0, 1.0, 0.0]
material = "white"
{objects}
[[lights]]
kind = "sun"
direction = [0.4, 1.0, 0.6]
irradiance = [3.0, 3.0, 3.0]
"""

_MESH = """
[[objects]]
shape = "mesh"
file = "{file}"
translate = {translate}
scale = {scale}
rotate_y = {rotate_y}
velocity = {velocity}
material = "white"
"""


def mesh_scene_toml(objects: str, width: int = 64, height: int = 48) -> str:
    return _MESH_SCENE.format(w=width, h=height, objects=objects)


def mesh_object(file, translate=(0.0, 0.0, 0.0), scale=1.0, rotate_y=0.0, velocity=(0.0, 0.0, 0.0)) -> str:
    """One `shape = "mesh"` object in white (its file relative to the scene file)."""
    return _MESH.format(file=file, translate=list(translate), scale=scale, rotate_y=rotate_y, velocity=list(velocity))
