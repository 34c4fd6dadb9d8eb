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
    vec4 specular_glossy;  // specular (F0 of dielectrics), glossy flag, 1 + base-colour texture layer (0: none), 0
};

// The lights NEE picks from: suns first (u_num_suns of them), then the other [[lights]], then the
// emissive objects (mgl_gi/scene/gpu.py: light_order). An emitting object's info.z is its light.
struct Light {
    ivec4 info;        // kind, object index (-1: none), mesh: first row in emitter_triangles[], rows
    vec4 a;            // quad: corner | point: position | sun: unit direction towards the light
                       // sphere: centre, radius | box: centre, rotate_y | mesh: translation at this frame
    vec4 b;            // quad: edge1 | sun: cos of the half angle (x), solid angle (y) | box: half size
    vec4 c;            // quad: edge2, area (w) | box: cos and sin of rotate_y (xy) | mesh: area (w)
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

// The scene's tables, read through these accessors: material_at(i), light_at(i),
// light_select_at(i), object_material(object), object_light(object) (-1: not a light),
// object_velocity(object) (metres per frame), and the counts NUM_LIGHTS and NUM_SUNS. With
// SCENE_TABLES (a pass's specialized variant: passes/base.py RenderPass.scene_tables) they
// are generated for the scene (mgl_gi/scene/codegen.py): constants, selected by the index, and
// the counts literals, so that llvmpipe folds what does not vary (a varying-index buffer read is
// a gather per lane); otherwise they read the buffers above.
#ifdef SCENE_TABLES
#include "generated/scene_tables.glsl"
#else
Material material_at(int i) { return materials[i]; }
Light light_at(int i) { return lights[i]; }
LightSelect light_select_at(int i) { return light_select[i]; }
int object_material(int object_index) { return objects[object_index].info.y; }
int object_light(int object_index) { return objects[object_index].info.z; }
vec3 object_velocity(int object_index) { return objects[object_index].velocity.xyz; }
#define NUM_LIGHTS u_num_lights
#define NUM_SUNS u_num_suns
#endif

struct Surface {
    vec3 albedo;
    float roughness;
    float metallic;
    float specular;
    vec3 emission;
};

Surface surface_of_material(int material_index) {
    Material m = material_at(material_index);
    return Surface(m.albedo_roughness.rgb, m.albedo_roughness.a, m.emission_metallic.a,
                   m.specular_glossy.x, m.emission_metallic.rgb);
}

// The surface of an object's own material (a mesh's parts and textures: surface_at(Hit)).
Surface surface_of(int object_index) {
    return surface_of_material(object_material(object_index));
}

#ifdef HAS_TEXTURES
// Base-colour textures of the meshes (mgl_gi/scene/mesh.py): one layer each, linear RGB,
// padded to the largest; sampled by hand (texelFetch, so that the NumPy reference
// mgl_gi/scene/mesh_reference.py reproduces it): bilinear between texel centres (+0.5),
// repeating, v = 0 at the image's bottom row.
uniform sampler2DArray u_mesh_textures;
uniform ivec2 u_texture_sizes[NUM_TEXTURES];

vec3 sample_base_color(int layer, vec2 uv) {
    ivec2 size = u_texture_sizes[layer];
    vec2 fsize = vec2(size);
    vec2 p = mod(vec2(uv.x, 1.0 - uv.y) * fsize - 0.5, fsize);   // texel i's centre at i
    p = mix(p, vec2(0.0), greaterThanEqual(p, fsize));              // mod of a tiny negative rounds to size
    vec2 f = floor(p);
    vec2 t = p - f;
    ivec2 i0 = ivec2(f);
    ivec2 i1 = ivec2(i0.x + 1 == size.x ? 0 : i0.x + 1, i0.y + 1 == size.y ? 0 : i0.y + 1);
    vec3 c00 = texelFetch(u_mesh_textures, ivec3(i0.x, i0.y, layer), 0).rgb;
    vec3 c10 = texelFetch(u_mesh_textures, ivec3(i1.x, i0.y, layer), 0).rgb;
    vec3 c01 = texelFetch(u_mesh_textures, ivec3(i0.x, i1.y, layer), 0).rgb;
    vec3 c11 = texelFetch(u_mesh_textures, ivec3(i1.x, i1.y, layer), 0).rgb;
    return mix(mix(c00, c10, t.x), mix(c01, c11, t.x), t.y);
}
#endif

// New rays start a little off the surface, on the side they leave from:
// an absolute part for the scene's size and a relative part for float32 at |p|.
vec3 offset_ray(vec3 p, vec3 n_geom, vec3 dir) {
    float eps = u_scene_eps + 2e-5 * max3(abs(p));
    return p + (dot(dir, n_geom) >= 0.0 ? n_geom : -n_geom) * eps;
}
