// The scene as packed by mgl_gi/scene/gpu.py (std430; keep both in step).
#include "lib/common.glsl"

#define SHAPE_SPHERE 0
#define SHAPE_BOX 1
#define SHAPE_PLANE 2
#define SHAPE_QUAD 3
#define SHAPE_TORUS 4
#define SHAPE_MANDELBULB 5
#define SHAPE_MESH 6

#define LIGHT_QUAD 0          // quad lights and emissive quads
#define LIGHT_POINT 1
#define LIGHT_SUN 2
#define LIGHT_SPHERE 3        // emissive spheres
#define LIGHT_BOX 4           // emissive boxes
#define LIGHT_MESH 5          // emissive triangle meshes

struct Object {
    vec4 a;            // sphere: centre, radius | box: centre, rotate_y (rad) | plane: point | quad: corner
                       // torus: centre, major | mandelbulb: centre, scale | mesh: bounds min at this frame
    vec4 b;            // box: half size | plane: unit normal | quad: edge1 | torus: minor | mandelbulb: power, iterations
                       // mesh: bounds max
    vec4 c;            // quad: edge2
    vec4 velocity;     // metres per frame (motion vectors)
    ivec4 info;        // shape, material index, light index (-1: none), mesh index (meshes[], lib/bvh.glsl)
};

struct Material {
    vec4 albedo_roughness;
    vec4 emission_metallic;
    vec4 specular_glossy;  // specular (F0 of dielectrics), glossy flag, 0, 0
};

// The lights NEE picks from: suns first (u_num_suns of them), then the other [[lights]], then the
// emissive objects (mgl_gi/scene/gpu.py: light_order). An emitting object's info.z is its light.
struct Light {
    ivec4 info;        // kind, object index (-1: none), mesh: first row in emitter_triangles[], rows
    vec4 a;            // quad: corner | point: position | sun: unit direction towards the light
                       // sphere: centre, radius | box: centre, rotate_y | mesh: translation at this frame
    vec4 b;            // quad: edge1 | sun: cos of the half angle (x), solid angle (y) | box: half size
    vec4 c;            // quad: edge2, area (w) | mesh: area (w)
    vec4 radiance;     // emitters: radiance | point: intensity | sun: irradiance (delta) or disc radiance
};

// What light selection knows of each light (lib/lights.glsl).
struct LightSelect {
    vec4 bound;        // bounding sphere: centre, radius | sun: unit direction, cos of the half angle
    vec4 cone;         // emission axis, cos of the spread of the emitter's normals (-1: all directions)
    float sin_o;       // sin of that spread | sun: sin of the half angle
    float phi;         // importance numerator (irradiance at unit distance, relative to the largest)
    float pmf;         // probability under power selection
    float prob;        // alias table: probability of keeping this entry
    int alias;         //              the entry taken otherwise
    int pad0, pad1, pad2;
};

layout(std430, binding = 0) readonly buffer ObjectBuffer { Object objects[]; };
layout(std430, binding = 1) readonly buffer MaterialBuffer { Material materials[]; };
layout(std430, binding = 2) readonly buffer LightBuffer { Light lights[]; };
layout(std430, binding = 7) readonly buffer LightSelectBuffer { LightSelect light_select[]; };

uniform int u_num_objects;
uniform int u_num_lights;
uniform int u_num_suns;
uniform vec3 u_env_radiance;
uniform float u_scene_eps;     // absolute part of the ray offset, from the scene's extent

struct Surface {
    vec3 albedo;
    float roughness;
    float metallic;
    float specular;
    vec3 emission;
};

Surface surface_of(int object_index) {
    Material m = materials[objects[object_index].info.y];
    return Surface(m.albedo_roughness.rgb, m.albedo_roughness.a, m.emission_metallic.a,
                   m.specular_glossy.x, m.emission_metallic.rgb);
}

// New rays start a little off the surface, on the side they leave from:
// an absolute part for the scene's size and a relative part for float32 at |p|.
vec3 offset_ray(vec3 p, vec3 n_geom, vec3 dir) {
    float eps = u_scene_eps + 2e-5 * max3(abs(p));
    return p + (dot(dir, n_geom) >= 0.0 ? n_geom : -n_geom) * eps;
}
