// Closest-hit and any-hit queries over the scene's objects: analytic shapes
// in closed form, SDF shapes (torus, mandelbulb) by sphere tracing (lib/sdf.glsl),
// triangle meshes through their BVH (lib/bvh.glsl).
#include "lib/scene.glsl"
#ifdef HAS_SDF
#include "lib/sdf.glsl"
#endif

struct Hit {
    float t;
    int object;        // -1: nothing hit
    vec3 normal;       // unit, outward (for quads and planes: their stated normal); geometric
    vec3 shading_normal;  // the normal to shade with: a mesh's interpolated vertex normal, else = normal
    int material;      // index into materials[]: the object's, or a mesh triangle's part material
    vec2 uv;           // texture coordinates (meshes with textures), else 0
};

Hit no_hit(float tmax) {
    Hit h;
    h.t = tmax;
    h.object = -1;
    h.normal = vec3(0.0, 1.0, 0.0);
    h.shading_normal = h.normal;
    h.material = 0;
    h.uv = vec2(0.0);
    return h;
}

// The surface at a hit: its material, with the base-colour texture at its UVs (HAS_TEXTURES).
Surface surface_at(Hit h) {
    Surface s = surface_of_material(h.material);
#ifdef HAS_TEXTURES
    int layer = int(materials[h.material].specular_glossy.z) - 1;
    if (layer >= 0) s.albedo *= sample_base_color(layer, h.uv);
#endif
    return s;
}

#ifdef HAS_MESH
#include "lib/bvh.glsl"

// The shading normal of a hit on the side of `n_facing` (its geometric normal turned
// towards wo); where the interpolated normal turns away from wo, the geometric one.
vec3 facing_shading_normal(Hit h, vec3 n_facing, vec3 wo) {
    vec3 ns = dot(h.shading_normal, n_facing) < 0.0 ? -h.shading_normal : h.shading_normal;
    return dot(ns, wo) > 0.0 ? ns : n_facing;
}
#endif

vec3 rotate_y(vec3 v, float angle) {
    float c = cos(angle), s = sin(angle);
    return vec3(c * v.x + s * v.z, v.y, -s * v.x + c * v.z);
}

bool hit_sphere(vec3 ro, vec3 rd, vec4 sph, float tmax, out float t, out vec3 n) {
    vec3 oc = ro - sph.xyz;
    float b = dot(oc, rd);
    float c = dot(oc, oc) - sph.w * sph.w;
    float h = b * b - c;
    if (h < 0.0) return false;
    h = sqrt(h);
    t = -b - h;
    if (t <= 0.0) t = -b + h;
    if (t <= 0.0 || t >= tmax) return false;
    n = (ro + t * rd - sph.xyz) / sph.w;
    return true;
}

bool hit_box(vec3 ro, vec3 rd, vec4 a, vec3 half_size, float tmax, out float t, out vec3 n) {
    vec3 o = rotate_y(ro - a.xyz, -a.w);
    vec3 d = rotate_y(rd, -a.w);
    vec3 inv = 1.0 / d;
    vec3 t1 = (-half_size - o) * inv;
    vec3 t2 = (half_size - o) * inv;
    vec3 tn = min(t1, t2), tf = max(t1, t2);
    float t_near = max(max(tn.x, tn.y), tn.z);
    float t_far = min(min(tf.x, tf.y), tf.z);
    if (t_near > t_far || t_far <= 0.0) return false;
    vec3 nl;
    if (t_near > 0.0) {
        t = t_near;
        nl = t_near == tn.x ? vec3(-sign(d.x), 0, 0) : (t_near == tn.y ? vec3(0, -sign(d.y), 0) : vec3(0, 0, -sign(d.z)));
    } else {
        t = t_far;
        nl = t_far == tf.x ? vec3(sign(d.x), 0, 0) : (t_far == tf.y ? vec3(0, sign(d.y), 0) : vec3(0, 0, sign(d.z)));
    }
    if (t >= tmax) return false;
    n = rotate_y(nl, a.w);
    return true;
}

bool hit_plane(vec3 ro, vec3 rd, vec3 p0, vec3 pn, float tmax, out float t) {
    float denom = dot(pn, rd);
    if (abs(denom) < 1e-12) return false;
    t = dot(p0 - ro, pn) / denom;
    return t > 0.0 && t < tmax;
}

bool hit_quad(vec3 ro, vec3 rd, vec3 corner, vec3 e1, vec3 e2, float tmax, out float t, out vec3 n) {
    vec3 nr = cross(e1, e2);
    n = normalize(nr);
    if (!hit_plane(ro, rd, corner, n, tmax, t)) return false;
    vec3 w = nr / dot(nr, nr);
    vec3 q = ro + t * rd - corner;
    float alpha = dot(w, cross(q, e2));
    float beta = dot(w, cross(e1, q));
    return alpha >= 0.0 && alpha <= 1.0 && beta >= 0.0 && beta <= 1.0;
}

#ifdef SCENE_CODE
// This scene's objects as straight code (mgl_gi/scene/codegen.py): the same tests, no loop.
#include "generated/scene_objects.glsl"
#else
// The analytic and SDF objects nearer than h.t; updates h.
void trace_objects(vec3 ro, vec3 rd, inout Hit h, bool any_hit) {
    for (int i = 0; i < u_num_objects; ++i) {
        Object o = objects[i];
        float t;
        vec3 n;
        bool hit = false;
        int shape = o.info.x;
        if (shape == SHAPE_SPHERE) {
            hit = hit_sphere(ro, rd, o.a, h.t, t, n);
        } else if (shape == SHAPE_BOX) {
            hit = hit_box(ro, rd, o.a, o.b.xyz, h.t, t, n);
        } else if (shape == SHAPE_PLANE) {
            hit = hit_plane(ro, rd, o.a.xyz, o.b.xyz, h.t, t);
            n = o.b.xyz;
        } else if (shape == SHAPE_QUAD) {
            hit = hit_quad(ro, rd, o.a.xyz, o.b.xyz, o.c.xyz, h.t, t, n);
        }
#ifdef HAS_MESH
        else if (shape == SHAPE_MESH) {
            continue;                    // traced through its BVH (trace_meshes)
        }
#endif
#ifdef HAS_SDF
        else {
            hit = march_sdf(o, ro, rd, h.t, t, n);
        }
#endif
        if (hit) {
            h.t = t;
            h.object = i;
            h.normal = n;
            h.shading_normal = n;
            h.material = o.info.y;
            h.uv = vec2(0.0);
            if (any_hit) return;
        }
    }
}
#endif

Hit trace_scene(vec3 ro, vec3 rd, float tmax, bool any_hit) {
    Hit h = no_hit(tmax);
#ifdef HAS_MESH
    // Meshes first: their hit bounds the sphere tracing of SDF shapes.
    if (trace_meshes(ro, rd, h, any_hit) && any_hit) return h;
#endif
    trace_objects(ro, rd, h, any_hit);
    return h;
}

bool occluded(vec3 ro, vec3 rd, float tmax) {
    return trace_scene(ro, rd, tmax, true).object >= 0;
}
