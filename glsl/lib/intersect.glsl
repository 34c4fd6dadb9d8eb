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
    int layer = int(material_at(h.material).specular_glossy.z) - 1;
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

// The closed-form tests below compute their result on every path and combine the conditions at
// the end, without early returns: on llvmpipe each return or branch becomes mask bookkeeping
// around all that follows (measured: 15% of the path tracer's time at 720p, issue 10). The out
// parameters are meaningful only where a test returns true.
bool hit_sphere(vec3 ro, vec3 rd, vec4 sph, float tmax, out float t, out vec3 n) {
    vec3 oc = ro - sph.xyz;
    float b = dot(oc, rd);
    float c = dot(oc, oc) - sph.w * sph.w;
    float h = b * b - c;
    float sq = sqrt(h);                  // NaN for h < 0: no hit
    t = -b - sq <= 0.0 ? -b + sq : -b - sq;   // the near root, else the far one (from inside)
    n = (ro + t * rd - sph.xyz) / sph.w;
    return !(h < 0.0) && !(t <= 0.0 || t >= tmax);
}

// A box rotated about y: its centre, the cosine and sine of its angle, its half size.
bool hit_box_cs(vec3 ro, vec3 rd, vec3 centre, float cos_a, float sin_a, vec3 half_size, float tmax, out float t,
                out vec3 n) {
    vec3 o = ro - centre;
    o = vec3(cos_a * o.x - sin_a * o.z, o.y, sin_a * o.x + cos_a * o.z);      // o rotated by -angle about +Y
    vec3 d = vec3(cos_a * rd.x - sin_a * rd.z, rd.y, sin_a * rd.x + cos_a * rd.z);
    vec3 inv = 1.0 / d;
    vec3 t1 = (-half_size - o) * inv;
    vec3 t2 = (half_size - o) * inv;
    vec3 tn = min(t1, t2), tf = max(t1, t2);
    float t_near = max(max(tn.x, tn.y), tn.z);
    float t_far = min(min(tf.x, tf.y), tf.z);
    bool inside = !(t_near > 0.0);      // the ray starts inside: it leaves through the far slab
    t = inside ? t_far : t_near;
    vec3 slabs = inside ? tf : tn;       // the face: the first axis whose slab gives t
    vec3 sg = inside ? sign(d) : -sign(d);
    vec3 nl = t == slabs.x ? vec3(sg.x, 0, 0) : (t == slabs.y ? vec3(0, sg.y, 0) : vec3(0, 0, sg.z));
    n = vec3(cos_a * nl.x + sin_a * nl.z, nl.y, -sin_a * nl.x + cos_a * nl.z);  // nl rotated by angle about +Y
    return !(t_near > t_far || t_far <= 0.0) && t < tmax;
}

bool hit_box(vec3 ro, vec3 rd, vec4 a, vec3 half_size, float tmax, out float t, out vec3 n) {
    return hit_box_cs(ro, rd, a.xyz, cos(a.w), sin(a.w), half_size, tmax, t, n);
}

bool hit_plane(vec3 ro, vec3 rd, vec3 p0, vec3 pn, float tmax, out float t) {
    float denom = dot(pn, rd);
    t = dot(p0 - ro, pn) / denom;
    return !(abs(denom) < 1e-12) && t > 0.0 && t < tmax;
}

bool hit_quad(vec3 ro, vec3 rd, vec3 corner, vec3 e1, vec3 e2, float tmax, out float t, out vec3 n) {
    vec3 nr = cross(e1, e2);
    n = normalize(nr);
    bool ok = hit_plane(ro, rd, corner, n, tmax, t);
    vec3 w = nr / dot(nr, nr);
    vec3 q = ro + t * rd - corner;
    float alpha = dot(w, cross(q, e2));
    float beta = dot(w, cross(e1, q));
    return ok && alpha >= 0.0 && alpha <= 1.0 && beta >= 0.0 && beta <= 1.0;
}

// A quad as the generated code gives it (mgl_gi/scene/codegen.py): its corner, unit normal n and
// the vectors pa = e2 x w, pb = w x e1 (w = e1 x e2 / |e1 x e2|^2), so that the barycentric
// alpha = w.(q x e2) and beta = w.(e1 x q) of hit_quad are q.pa and q.pb (q = hit - corner): one
// dot product each, folded further where the quad is axis-aligned.
bool hit_quad_planes(vec3 ro, vec3 rd, vec3 corner, vec3 n, vec3 pa, vec3 pb, float tmax, out float t) {
    bool ok = hit_plane(ro, rd, corner, n, tmax, t);
    vec3 q = ro + t * rd - corner;
    float alpha = dot(q, pa), beta = dot(q, pb);
    return ok && alpha >= 0.0 && alpha <= 1.0 && beta >= 0.0 && beta <= 1.0;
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

// A shadow ray of NEE (lib/lights.glsl): from a point on a surface towards a light, up to tmax.
// With the scene's generated code, only the objects that may block some light's shadow ray
// are tested (mgl_gi/scene/codegen.py: shadow_occluders); not for rays of any other kind.
bool occluded(vec3 ro, vec3 rd, float tmax) {
#ifdef SCENE_CODE
#ifdef HAS_MESH
    Hit h = no_hit(tmax);
    if (trace_meshes(ro, rd, h, true)) return true;
#endif
    return occluded_objects(ro, rd, tmax);
#else
    return trace_scene(ro, rd, tmax, true).object >= 0;
#endif
}
