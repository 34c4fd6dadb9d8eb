// Triangle meshes: one BVH per scene mesh (binned SAH, built by mgl_gi/scene/bvh.py), packed
// by mgl_gi/scene/gpu.py (std430; keep both in step); traversed near child first with a
// short stack; triangles intersected watertight (Woop, Benthin, Wald 2013, JCGT 2(1)).
// Included by lib/intersect.glsl only where the scene has meshes (HAS_MESH).

#define BVH_STACK_SIZE 32      // = bvh.MAX_DEPTH: the builder puts no leaf deeper

struct BvhNode {
    vec3 bmin;
    int left_first;    // interior (count 0): first child, the second follows; leaf: first triangle
    vec3 bmax;
    int count;         // triangles in a leaf; 0 for an interior node
};

struct Triangle {
    vec3 v0;
    int mesh;          // index into meshes[]
    vec3 v1;
    int has_normals;   // 1: triangle_normals[] holds its vertex normals
    vec3 v2;
    int part;          // index into its mesh's part materials (from MeshInstance.info.w)
};

struct MeshInstance {
    vec4 offset;       // translation since frame 0 (velocity * frame); vertices are stored at frame 0
    ivec4 info;        // root node, object index, material index (the object's), first part material
                       // (-1: the object names a material, every triangle has it)
};

layout(std430, binding = 3) readonly buffer MeshBuffer { MeshInstance meshes[]; };
layout(std430, binding = 4) readonly buffer BvhNodeBuffer { BvhNode bvh_nodes[]; };
layout(std430, binding = 5) readonly buffer TriangleBuffer { Triangle triangles[]; };
layout(std430, binding = 6) readonly buffer TriangleNormalBuffer { uvec4 triangle_normals[]; };  // 3 octahedral
#ifdef HAS_TEXTURES
struct TriangleUv {
    vec4 uv01;         // texture coordinates of corners 0 (xy) and 1 (zw)
    vec4 uv2;          // ... of corner 2 (xy)
};
layout(std430, binding = 9) readonly buffer TriangleUvBuffer { TriangleUv triangle_uvs[]; };
#endif

uniform int u_num_meshes;

// The ray, sheared so that it runs along +Z from the origin (Woop et al., section 3).
struct WatertightRay {
    vec3 org;
    ivec3 k;           // kx, ky, kz: the axes permuted so that kz is the largest of |dir|
    vec3 shear;        // Sx, Sy, Sz
};

WatertightRay watertight_ray(vec3 org, vec3 dir) {
    vec3 a = abs(dir);
    int kz = a.x > a.y ? (a.x > a.z ? 0 : 2) : (a.y > a.z ? 1 : 2);
    int kx = kz == 2 ? 0 : kz + 1;
    int ky = kx == 2 ? 0 : kx + 1;
    if (dir[kz] < 0.0) { int t = kx; kx = ky; ky = t; }   // keep the winding
    WatertightRay r;
    r.org = org;
    r.k = ivec3(kx, ky, kz);
    r.shear = vec3(dir[kx] / dir[kz], dir[ky] / dir[kz], 1.0 / dir[kz]);
    return r;
}

// t and the barycentric weights of (p0, p1, p2). A point on an edge counts as inside for
// either winding, and the edge functions of a shared edge are computed from the same two
// sheared vertices with the same operations (`precise`: no fused multiply-add that would
// round them differently), so no ray passes between two triangles that share an edge.
bool hit_triangle(WatertightRay r, vec3 p0, vec3 p1, vec3 p2, float tmax, out float t, out vec3 bary) {
    precise vec3 a = p0 - r.org, b = p1 - r.org, c = p2 - r.org;
    int kx = r.k.x, ky = r.k.y, kz = r.k.z;
    precise float ax = a[kx] - r.shear.x * a[kz], ay = a[ky] - r.shear.y * a[kz];
    precise float bx = b[kx] - r.shear.x * b[kz], by = b[ky] - r.shear.y * b[kz];
    precise float cx = c[kx] - r.shear.x * c[kz], cy = c[ky] - r.shear.y * c[kz];
    precise float u = cx * by - cy * bx;
    precise float v = ax * cy - ay * cx;
    precise float w = bx * ay - by * ax;
    if ((u < 0.0 || v < 0.0 || w < 0.0) && (u > 0.0 || v > 0.0 || w > 0.0)) return false;
    float det = u + v + w;
    if (det == 0.0) return false;
    float inv = 1.0 / det;
    t = (u * a[kz] + v * b[kz] + w * c[kz]) * r.shear.z * inv;
    if (!(t > 0.0 && t < tmax)) return false;
    bary = vec3(u, v, w) * inv;
    return true;
}

// Entry distance into a box, or INF. The far distance is widened by 2 gamma(3) in float32
// (Ize 2013, "Robust BVH ray traversal") so that rounding never culls a box the ray touches.
float hit_bvh_box(vec3 bmin, vec3 bmax, vec3 org, vec3 inv_dir, float tmax) {
    vec3 t0 = (bmin - org) * inv_dir, t1 = (bmax - org) * inv_dir;
    vec3 tn = min(t0, t1), tf = max(t0, t1);
    float t_near = max(max(tn.x, tn.y), max(tn.z, 0.0));
    float t_far = min(min(tf.x, tf.y), tf.z) * 1.0000004;
    return t_near <= min(t_far, tmax) ? t_near : INF;
}

vec3 oct_decode(uint code) {
    vec2 e = unpackSnorm2x16(code);
    vec3 n = vec3(e, 1.0 - abs(e.x) - abs(e.y));
    float f = max(-n.z, 0.0);
    n.xy += vec2(n.x >= 0.0 ? -f : f, n.y >= 0.0 ? -f : f);
    return normalize(n);
}

// Fills in a hit on triangle `tri` (already found at h.t): object, material (the part's, or
// the object's), texture coordinates, geometric normal (by the winding, p0 p1 p2
// counter-clockwise seen from outside) and the smooth shading normal.
void mesh_hit_attributes(int tri, vec3 bary, inout Hit h) {
    Triangle tr = triangles[tri];
    ivec4 info = meshes[tr.mesh].info;
    h.object = info.y;
    h.material = info.w >= 0 ? info.w + tr.part : info.z;
#ifdef HAS_TEXTURES
    TriangleUv uv = triangle_uvs[tri];
    h.uv = bary.x * uv.uv01.xy + bary.y * uv.uv01.zw + bary.z * uv.uv2.xy;
#endif
    h.normal = normalize(cross(tr.v1 - tr.v0, tr.v2 - tr.v0));
    h.shading_normal = h.normal;
    if (tr.has_normals != 0) {
        uvec4 codes = triangle_normals[tri];
        vec3 ns = bary.x * oct_decode(codes.x) + bary.y * oct_decode(codes.y) + bary.z * oct_decode(codes.z);
        float len2 = dot(ns, ns);
        if (len2 > 1e-12) h.shading_normal = ns * inversesqrt(len2);
    }
}

// The closest (or, with any_hit, any) triangle of mesh `mesh` nearer than h.t; updates h.
bool trace_mesh(int mesh, vec3 ro, vec3 rd, inout Hit h, bool any_hit) {
    MeshInstance inst = meshes[mesh];
    vec3 org = ro - inst.offset.xyz;
    WatertightRay wr = watertight_ray(org, rd);
    // No zero components: 0 * inf would give NaN in the slab test.
    vec3 safe = mix(rd, vec3(1e-30), lessThan(abs(rd), vec3(1e-30)));
    vec3 inv_dir = 1.0 / safe;
    int stack[BVH_STACK_SIZE];
    float stack_t[BVH_STACK_SIZE];
    int sp = 0;
    int node = inst.info.x;
    int best = -1;
    vec3 best_bary = vec3(0.0);
    if (hit_bvh_box(bvh_nodes[node].bmin, bvh_nodes[node].bmax, org, inv_dir, h.t) >= INF) return false;
    while (true) {
        BvhNode n = bvh_nodes[node];
        if (n.count > 0) {
            for (int i = n.left_first; i < n.left_first + n.count; ++i) {
                Triangle tr = triangles[i];
                float t;
                vec3 bary;
                if (hit_triangle(wr, tr.v0, tr.v1, tr.v2, h.t, t, bary)) {
                    h.t = t;
                    best = i;
                    best_bary = bary;
                    if (any_hit) break;
                }
            }
            if (any_hit && best >= 0) break;
        } else {
            int c = n.left_first;
            float t0 = hit_bvh_box(bvh_nodes[c].bmin, bvh_nodes[c].bmax, org, inv_dir, h.t);
            float t1 = hit_bvh_box(bvh_nodes[c + 1].bmin, bvh_nodes[c + 1].bmax, org, inv_dir, h.t);
            if (t0 < INF || t1 < INF) {
                int near = t0 <= t1 ? c : c + 1;
                if (t0 < INF && t1 < INF) {       // visit the nearer child first, the farther later
                    stack[sp] = t0 <= t1 ? c + 1 : c;
                    stack_t[sp] = max(t0, t1);
                    ++sp;
                }
                node = near;
                continue;
            }
        }
        // Pop the next subtree that may still hold a nearer hit.
        while (sp > 0 && stack_t[sp - 1] >= h.t) --sp;
        if (sp == 0) break;
        --sp;
        node = stack[sp];
    }
    if (best < 0) return false;
    mesh_hit_attributes(best, best_bary, h);
    return true;
}

bool trace_meshes(vec3 ro, vec3 rd, inout Hit h, bool any_hit) {
    bool found = false;
    for (int m = 0; m < u_num_meshes; ++m) {
        if (trace_mesh(m, ro, rd, h, any_hit)) {
            found = true;
            if (any_hit) return true;
        }
    }
    return found;
}

// The hit of a ray on a triangle known to be seen along it (the rasterized visibility
// buffer): t from the triangle's plane, so a ray at the very edge of a raster-covered pixel
// still gets a point on the surface.
bool resolve_triangle(int tri, vec3 ro, vec3 rd, inout Hit h) {
    Triangle tr = triangles[tri];
    vec3 org = ro - meshes[tr.mesh].offset.xyz;
    vec3 e1 = tr.v1 - tr.v0, e2 = tr.v2 - tr.v0;
    vec3 pv = cross(rd, e2);
    float det = dot(e1, pv);
    if (det == 0.0) return false;
    float inv = 1.0 / det;
    vec3 s = org - tr.v0;
    vec3 q = cross(s, e1);
    float t = dot(e2, q) * inv;
    if (!(t > 0.0 && t < h.t)) return false;
    float b1 = dot(s, pv) * inv, b2 = dot(rd, q) * inv;
    h.t = t;
    mesh_hit_attributes(tri, vec3(1.0 - b1 - b2, b1, b2), h);
    return true;
}
