// Next-event estimation: one light picked per shading point, one point (or direction) on it, one
// shadow ray. Every emitter is a light: quad lights, point lights, suns, and the emissive spheres
// (sampled by their visible cone), boxes (a face turned towards the point, then uniform on it),
// quads (as quad lights) and meshes (a triangle by area, then uniform on it). Emissive planes and
// SDF shapes are left to BSDF sampling. BSDF-sampled hits on any light, and on sun discs, are
// weighted by the power heuristic against this strategy's density (light_hit_pdf below, the
// selection probability included), so nothing is counted twice. The oracle is
// mgl_gi/oracle/lib/lights.py; its docstring states the shared protocol.
//
// Light selection, one of (a #define from the pass; mgl_gi/scene/light_selection.py):
//   LIGHT_SELECT_UNIFORM     1 / n
//   LIGHT_SELECT_POWER       an alias table by estimated power: O(1), for many lights
//   LIGHT_SELECT_IMPORTANCE  per point, proportional to a bound on the light's unshadowed
//                            irradiance (pbrt-v4's LightBounds::Importance), suns included: O(n)
//   LIGHT_SELECT_NONE        no NEE: BSDF sampling alone (a reference for tests)
// Each kind's code is compiled only where the scene has that kind (HAS_SUN, HAS_BOX_LIGHT, ...):
// on llvmpipe a branch inside the path loop costs about all of its sides.
#include "lib/shadow.glsl"
#include "lib/intersect.glsl"
#include "lib/brdf.glsl"

#ifdef HAS_MESH_LIGHT
struct EmitterTriangle {
    float prob;            // alias table over a mesh's triangles by area: keep this row ...
    int triangle;          // ... whose triangle (index into triangles[]) is this,
    int alias_triangle;    // ... else take this one
    int pad;
};
layout(std430, binding = 8) readonly buffer EmitterTriangleBuffer { EmitterTriangle emitter_triangles[]; };
#endif

// The light of a kind the scene has one of (mgl_gi/scene/codegen.py: LIGHT_ROW_<kind>, from the
// scene's tables): inside that kind's code its row's constants, where `l` (the selected light) is
// a select on the light index per component; otherwise `l`.
#ifdef LIGHT_ROW_QUAD
#define QUAD_LIGHT(l) light_at(LIGHT_ROW_QUAD)
#else
#define QUAD_LIGHT(l) (l)
#endif
#ifdef LIGHT_ROW_POINT
#define POINT_LIGHT(l) light_at(LIGHT_ROW_POINT)
#else
#define POINT_LIGHT(l) (l)
#endif
#ifdef LIGHT_ROW_SUN
#define SUN_LIGHT(l) light_at(LIGHT_ROW_SUN)
#else
#define SUN_LIGHT(l) (l)
#endif
#ifdef LIGHT_ROW_SPHERE
#define SPHERE_LIGHT(l) light_at(LIGHT_ROW_SPHERE)
#else
#define SPHERE_LIGHT(l) (l)
#endif
#ifdef LIGHT_ROW_BOX
#define BOX_LIGHT(l) light_at(LIGHT_ROW_BOX)
#else
#define BOX_LIGHT(l) (l)
#endif
#ifdef LIGHT_ROW_MESH
#define MESH_LIGHT(l) light_at(LIGHT_ROW_MESH)
#else
#define MESH_LIGHT(l) (l)
#endif
#if defined(HAS_BOX_LIGHT) && defined(LIGHT_ROW_BOX)
#define BOX_WEIGHTS_AT_VERTEX     // the one box light's face weights: computed once per vertex
#endif

// What NEE at a vertex (p, n) leaves for the MIS weights of the BSDF ray from there (light_hit_pdf,
// escaped_radiance): the selection's sum of importance, and the one box light's face weights at p.
struct LightVertex {
    float select_total;
    float visibility;    // a delta light's sample (index i): i + 1 where it lights p, -(i + 1) where not; 0: another sample (lib/shadow.glsl)
#ifdef BOX_WEIGHTS_AT_VERTEX
    vec3 box_w;
#endif
};

float power_heuristic(float a, float b) {
    float a2 = a * a, b2 = b * b;
    return a2 + b2 > 0.0 ? a2 / (a2 + b2) : 0.0;
}

// --- light selection ------------------------------------------------------------------------

#ifdef LIGHT_SELECT_IMPORTANCE
// LIGHT_COUNT = NUM_LIGHTS, as a constant: the selection loop unrolls (measured 4% of the pass).
// A bound on the irradiance light i gives at p (normal n), relative to the other lights': its phi
// over the squared distance to its bounding sphere's centre (at least the radius squared), times
// the cosine at the emitter (the angle from its normal cone to p, less the angle theta_u that the
// bounding sphere subtends; 0 beyond 90 degrees) and at the receiver (theta_i less theta_u).
// Suns: phi cos(theta_i less the disc's half angle). Angles are differences clamped at 0,
// cos(max(0, a - b)), from their cosines and sines (2 or 3 square roots in all).
float light_importance(int i, vec3 p, vec3 n) {
    LightSelect ls = light_select_at(i);
#ifdef HAS_SUN
    if (i < NUM_SUNS) {
        float c = dot(n, ls.bound.xyz), sn = sqrt(max(0.0, 1.0 - c * c));
        return max(0.0, ls.phi * (c >= ls.bound.w ? 1.0 : c * ls.bound.w + sn * ls.sin_o));
    }
#endif
    vec3 d = p - ls.bound.xyz;
    float d2 = max(dot(d, d), 1e-30);
    float r2 = ls.bound.w * ls.bound.w;
    float inv_d = inversesqrt(d2);
    vec3 wl = d * inv_d;                                        // from the light towards p
    bool outside = d2 > r2;
    float sin_u = outside ? ls.bound.w * inv_d : 0.0;
    float cos_u = outside ? sqrt(max(0.0, 1.0 - sin_u * sin_u)) : -1.0;
    float cos_p = 1.0;                  // the emitter's cosine; 1 for normals in every direction
    if (ls.cone.w > -1.0) {             // the same for all lanes (i is): a real branch, even on llvmpipe
        float cos_w = dot(ls.cone.xyz, wl), sin_w = sqrt(max(0.0, 1.0 - cos_w * cos_w));
        bool within = cos_w >= ls.cone.w;                       // inside the normal cone
        float cos_x = within ? 1.0 : cos_w * ls.cone.w + sin_w * ls.sin_o;
        float sin_x = within ? 0.0 : sin_w * ls.cone.w - cos_w * ls.sin_o;
        cos_p = cos_x >= cos_u ? 1.0 : cos_x * cos_u + sin_x * sin_u;
    }
    float cos_i = -dot(n, wl), sin_i = sqrt(max(0.0, 1.0 - cos_i * cos_i));
    float cos_ip = cos_i >= cos_u ? 1.0 : cos_i * cos_u + sin_i * sin_u;
    return cos_p > 0.0 ? max(0.0, ls.phi * cos_p * cos_ip / max(d2, r2)) : 0.0;
}

// Each light's importance at the last point select_light ran at (this invocation's own copy).
float selected_importance[LIGHT_COUNT];

// selected_importance[li], li varying: a select per light (constant indices: registers, where a
// varying index into a local array is a gather from memory on llvmpipe).
float selected_importance_of(int li) {
    float w = 0.0;
    for (int i = 0; i < LIGHT_COUNT; ++i) w = i == li ? selected_importance[i] : w;
    return w;
}
#endif

// The probability that NEE at p (normal n) picks light li. `total`: the sum of the importance
// of all lights at (p, n), as select_light returned it there (importance selection only).
float light_select_pmf(int li, vec3 p, vec3 n, float total) {
#if defined(LIGHT_SELECT_IMPORTANCE)
    return total > 0.0 ? selected_importance_of(li) / total : 0.0;
#elif defined(LIGHT_SELECT_POWER)
    return light_select_at(li).pmf;
#elif defined(LIGHT_SELECT_NONE)
    return 0.0;
#else
    return 1.0 / float(NUM_LIGHTS);
#endif
}

// Picks a light with u (and, for the alias table, coin); -1 if none can contribute. `total`
// returns the sum of the lights' importance at (p, n) for light_select_pmf (importance only).
// Importance: one pass, each light with w > 0 replacing the choice so far with probability
// w / (the running sum), u rescaled to stay uniform (a weighted reservoir of one): light i ends
// chosen with probability w_i / total.
int select_light(float u, float coin, vec3 p, vec3 n, out float pmf, out float total) {
    total = 0.0;
#if defined(LIGHT_SELECT_IMPORTANCE)
    int chosen = -1;
    float w_chosen = 0.0;
    for (int i = 0; i < LIGHT_COUNT; ++i) {     // unrolled; selects, no branches
        float w = light_importance(i, p, n);
        selected_importance[i] = w;
        bool counts = w > 0.0;
        float running = total + w;
        float q = w / running;
        bool take = counts && u < q;
        chosen = take ? i : chosen;
        w_chosen = take ? w : w_chosen;
        u = counts ? (take ? u / q : min((u - q) / (1.0 - q), 0.99999994)) : u;
        total = counts ? running : total;
    }
    pmf = chosen >= 0 ? w_chosen / total : 0.0;
    return chosen;
#elif defined(LIGHT_SELECT_NONE)
    pmf = 0.0;
    return -1;
#elif defined(LIGHT_SELECT_POWER)
    int j = min(int(u * float(NUM_LIGHTS)), NUM_LIGHTS - 1);
    LightSelect lj = light_select_at(j);
    int i = coin < lj.prob ? j : lj.alias;
    pmf = light_select_at(i).pmf;
    return i;
#else
    pmf = 1.0 / float(NUM_LIGHTS);
    return NUM_LIGHTS == 1 ? 0 : min(int(u * float(NUM_LIGHTS)), NUM_LIGHTS - 1);   // u < 1: the same
#endif
}

// --- emitters' geometry ---------------------------------------------------------------------

#ifdef HAS_SPHERE_LIGHT
// 1 - cos of the half angle of the cone a sphere (r^2) subtends at squared distance d2 > r2,
// without the cancellation of 1 - sqrt(1 - x) for small spheres far away.
float sphere_cone_one_minus_cos(float r2, float d2) {
    float x = r2 / d2;
    return x / (1.0 + sqrt(max(0.0, 1.0 - x)));
}
#endif

#ifdef HAS_BOX_LIGHT
// The faces of box light l turned towards p, weighted by their solid angle as a small face would
// subtend it: area (|o_a| - h_a) / d^3, o = p in the box's frame, d the distance to the face's
// centre; 0 for faces turned away. `o` returns p in the box's frame.
// A box light's frame: its rotation about y by the cosine and sine in its record (no cos/sin here).
vec3 box_light_to_local(Light l, vec3 v) { return vec3(l.c.x * v.x - l.c.y * v.z, v.y, l.c.y * v.x + l.c.x * v.z); }
vec3 box_light_to_world(Light l, vec3 v) { return vec3(l.c.x * v.x + l.c.y * v.z, v.y, -l.c.y * v.x + l.c.x * v.z); }

vec3 box_face_weights(Light l, vec3 p, out vec3 o) {
    o = box_light_to_local(l, p - l.a.xyz);
    vec3 h = l.b.xyz;
    vec3 w;
    for (int k = 0; k < 3; ++k) {
        float above = abs(o[k]) - h[k];
        vec3 d = o;
        d[k] -= (o[k] > 0.0 ? h[k] : -h[k]);
        float d2 = dot(d, d);
        float area = 4.0 * h[(k + 1) % 3] * h[(k + 2) % 3];
        w[k] = above > 0.0 ? area * above / (d2 * sqrt(d2)) : 0.0;
    }
    return w;
}
#endif

// Solid-angle density with which NEE at p (normal n) picks direction wi towards light li, whose
// surface a ray from there met at distance t with outward normal n_light (BSDF hits, MIS).
// `lv`: what direct_light returned at (p, n).
float light_hit_pdf(int li, vec3 p, vec3 n, LightVertex lv, vec3 wi, float t, vec3 n_light) {
    Light l = light_at(max(li, 0));    // no early returns (lib/intersect.glsl): -1 gives 0 at the end
    int kind = l.info.x;
    float pdf = 0.0;
    float cos_l = -dot(wi, n_light);
#ifdef HAS_QUAD_LIGHT
    if (kind == LIGHT_QUAD) pdf = t * t / (QUAD_LIGHT(l).c.w * cos_l);
#endif
#ifdef HAS_SPHERE_LIGHT
    if (kind == LIGHT_SPHERE) {
        Light ls = SPHERE_LIGHT(l);
        vec3 dc = ls.a.xyz - p;
        float d2 = dot(dc, dc), r2 = ls.a.w * ls.a.w;
        pdf = d2 > r2 ? 1.0 / (2.0 * PI * sphere_cone_one_minus_cos(r2, d2)) : 0.0;
    }
#endif
#ifdef HAS_BOX_LIGHT
    if (kind == LIGHT_BOX) {
        Light lb = BOX_LIGHT(l);
#ifdef BOX_WEIGHTS_AT_VERTEX
        vec3 w = lv.box_w;
#else
        vec3 o;
        vec3 w = box_face_weights(lb, p, o);
#endif
        vec3 nl = abs(box_light_to_local(lb, n_light));
        int a = nl.x >= nl.y && nl.x >= nl.z ? 0 : (nl.y >= nl.z ? 1 : 2);
        float total = w.x + w.y + w.z;
        vec3 h = lb.b.xyz;           // selects on the axis (no varying index into a vector)
        float area = a == 0 ? 4.0 * h.y * h.z : (a == 1 ? 4.0 * h.z * h.x : 4.0 * h.x * h.y);
        float w_a = a == 0 ? w.x : (a == 1 ? w.y : w.z);
        pdf = total > 0.0 ? w_a / total * t * t / (area * cos_l) : 0.0;
    }
#endif
#ifdef HAS_MESH_LIGHT
    if (kind == LIGHT_MESH) pdf = t * t / (MESH_LIGHT(l).c.w * cos_l);
#endif
    return li >= 0 && !(cos_l <= 0.0) && pdf > 0.0 ? pdf * light_select_pmf(max(li, 0), p, n, lv.select_total) : 0.0;
}

// Radiance arriving along an escaping ray from p (normal n; `select_total` from direct_light
// there): the sky, and sun discs (MIS-weighted unless the ray came from a delta lobe or the
// camera, `pdf_brdf` = 0).
vec3 escaped_radiance(vec3 rd, float pdf_brdf, vec3 p, vec3 n, float select_total) {
    vec3 L = u_env_radiance;
#ifdef HAS_SUN
    for (int i = 0; i < NUM_SUNS; ++i) {
        Light l = light_at(i);
        if (l.b.x >= 1.0) continue;                            // delta suns cannot be hit
        if (dot(rd, l.a.xyz) >= l.b.x) {
            float w = pdf_brdf > 0.0 ? power_heuristic(pdf_brdf, light_select_pmf(i, p, n, select_total) / l.b.y) : 1.0;
            L += w * l.radiance.rgb;
        }
    }
#endif
    return L;
}

// Direct light at p (normal n facing wo, geometric normal ng), split into the matte and glossy
// parts of the BRDF. u (light stream): x picks the light, (y, z) the point on it, w a box's face
// or a mesh's triangle; v (the extra light stream): x the alias coin of power selection, y that
// of a mesh's triangle. `lv` returns what the MIS weights of the BSDF ray from (p, n) need.
void direct_light(Surface s, vec3 p, vec3 n, vec3 ng, vec3 wo, float p_glossy, vec4 u, vec4 v,
                  out vec3 L_matte, out vec3 L_glossy, out LightVertex lv) {
    L_matte = vec3(0.0);
    L_glossy = vec3(0.0);
    lv.select_total = 0.0;
    lv.visibility = 0.0;
#ifdef BOX_WEIGHTS_AT_VERTEX
    vec3 box_o;
    lv.box_w = box_face_weights(light_at(LIGHT_ROW_BOX), p, box_o);
#endif
#ifdef LIGHT_SELECT_NONE
    return;
#endif
    if (NUM_LIGHTS == 0) return;       // uniform (a literal in the specialized variant)
    // No early returns below: the sample's validity is `ok`, its contribution selected at the end
    // (on llvmpipe each return is mask bookkeeping around all that follows; lib/intersect.glsl).
    float select;
    int li = select_light(u.x, v.x, p, n, select, lv.select_total);
    bool ok = li >= 0;
    Light l = light_at(max(li, 0));
    int kind = l.info.x;
    vec3 wi = n;
    float dist = INF;
    vec3 Li = vec3(0.0);   // radiance (area, disc) or intensity-like term, already divided by the pdf
    float pdf_light = 0.0; // solid-angle pdf, 0 for delta lights (no MIS)
    bool delta_light = false;   // a point light or a delta sun: lv.visibility's code
    // Area emitters give a point y with normal nl and its area density (the face choice included).
    bool on_area = false;
    vec3 y = vec3(0.0), nl = vec3(0.0, 1.0, 0.0);
    float pdf_area = 0.0;
#ifdef HAS_QUAD_LIGHT
    if (kind == LIGHT_QUAD) {
        Light lq = QUAD_LIGHT(l);
        on_area = true;
        y = lq.a.xyz + u.y * lq.b.xyz + u.z * lq.c.xyz;
        nl = normalize(cross(lq.b.xyz, lq.c.xyz));
        pdf_area = 1.0 / lq.c.w;
    }
#endif
#ifdef HAS_BOX_LIGHT
    if (kind == LIGHT_BOX) {
        Light lb = BOX_LIGHT(l);
#ifdef BOX_WEIGHTS_AT_VERTEX
        vec3 o = box_o, w = lv.box_w;
#else
        vec3 o;
        vec3 w = box_face_weights(lb, p, o);
#endif
        float total = w.x + w.y + w.z;
        ok = ok && total > 0.0;                                // inside the box: nothing faces p
        // The face a: the first facing one whose running sum of weights exceeds u.w * total (else
        // the last facing one); as selects on the three axes (a varying index into a vector is a
        // gather on llvmpipe).
        float target = u.w * total;
        float acc1 = w.x + w.y, acc2 = acc1 + w.z;
        int last = w.z > 0.0 ? 2 : (w.y > 0.0 ? 1 : 0);
        int a = w.x > 0.0 && target < w.x ? 0 : (w.y > 0.0 && target < acc1 ? 1 : (w.z > 0.0 && target < acc2 ? 2 : last));
        vec3 h = lb.b.xyz;
        float side = (a == 0 ? o.x : (a == 1 ? o.y : o.z)) > 0.0 ? 1.0 : -1.0;
        float ub = (2.0 * u.y - 1.0), uc = (2.0 * u.z - 1.0);    // along the axes a + 1 and a + 2 (mod 3)
        vec3 local = a == 0 ? vec3(side * h.x, ub * h.y, uc * h.z)
                            : (a == 1 ? vec3(uc * h.x, side * h.y, ub * h.z) : vec3(ub * h.x, uc * h.y, side * h.z));
        vec3 axis = a == 0 ? vec3(side, 0.0, 0.0) : (a == 1 ? vec3(0.0, side, 0.0) : vec3(0.0, 0.0, side));
        float face_area = a == 0 ? 4.0 * h.y * h.z : (a == 1 ? 4.0 * h.z * h.x : 4.0 * h.x * h.y);
        float w_a = a == 0 ? w.x : (a == 1 ? w.y : w.z);
        on_area = true;
        y = lb.a.xyz + box_light_to_world(lb, local);
        nl = box_light_to_world(lb, axis);
        pdf_area = w_a / total / face_area;
    }
#endif
#ifdef HAS_MESH_LIGHT
    if (kind == LIGHT_MESH) {
        Light lm = MESH_LIGHT(l);
        int rows = lm.info.w;
        EmitterTriangle e = emitter_triangles[lm.info.z + min(int(u.w * float(rows)), rows - 1)];
        Triangle tr = triangles[v.y < e.prob ? e.triangle : e.alias_triangle];
        float su = sqrt(u.y);
        on_area = true;
        y = (1.0 - su) * tr.v0 + (su * (1.0 - u.z)) * tr.v1 + (su * u.z) * tr.v2 + lm.a.xyz;
        nl = normalize(cross(tr.v1 - tr.v0, tr.v2 - tr.v0));
        pdf_area = 1.0 / lm.c.w;
    }
#endif
    if (on_area) {
        vec3 d = y - p;
        float d2 = dot(d, d);
        wi = d * inversesqrt(d2);
        float cos_l = -dot(wi, nl);
        ok = ok && !(cos_l <= 0.0);              // one-sided emitter seen from behind
        pdf_light = select * pdf_area * d2 / cos_l;
        Li = l.radiance.rgb * (1.0 / pdf_light);
    }
#ifdef HAS_SPHERE_LIGHT
    if (kind == LIGHT_SPHERE) {                  // uniform in the cone the sphere subtends
        Light ls = SPHERE_LIGHT(l);
        vec3 dc = ls.a.xyz - p;
        float d2 = dot(dc, dc), r2 = ls.a.w * ls.a.w;
        ok = ok && !(d2 <= r2);                  // inside: its one-sided surface faces away
        float omc = sphere_cone_one_minus_cos(r2, d2);
        float k = u.y * omc;
        float cos_t = 1.0 - k, sin_t = sqrt(max(0.0, k * (2.0 - k)));
        vec3 axis = dc * inversesqrt(d2), t, b;
        make_basis(axis, t, b);
        wi = frame_direction(t, b, axis, unit_circle(u.z), sin_t, cos_t);
        pdf_light = select / (2.0 * PI * omc);
        Li = l.radiance.rgb * (1.0 / pdf_light);
    }
#endif
#ifdef HAS_POINT_LIGHT
    if (kind == LIGHT_POINT) {
        vec3 d = POINT_LIGHT(l).a.xyz - p;
        float d2 = dot(d, d);
        dist = sqrt(d2);
        wi = d / dist;
        Li = l.radiance.rgb * (1.0 / (d2 * select));
        delta_light = true;
    }
#endif
#ifdef HAS_SUN
    if (kind == LIGHT_SUN) {
        Light ls = SUN_LIGHT(l);
        dist = INF;
        if (ls.b.x >= 1.0) {                     // a delta sun: irradiance (one sun: a constant condition)
            wi = ls.a.xyz;
            Li = l.radiance.rgb * (1.0 / select);
            delta_light = true;
        } else {                                 // a sun disc: uniform in its cone
            float cos_t = 1.0 - u.y * (1.0 - ls.b.x);
            float sin_t = sqrt(max(0.0, 1.0 - cos_t * cos_t));
            vec3 t, b;
            make_basis(ls.a.xyz, t, b);
            wi = frame_direction(t, b, ls.a.xyz, unit_circle(u.z), sin_t, cos_t);
            pdf_light = select / ls.b.y;
            Li = l.radiance.rgb * (1.0 / pdf_light);
        }
    }
#endif
    // The shadow ray, from the offset origin (computed once, here, for every kind): to an area
    // light, up to just short of where it meets the light's plane from there (measured from p,
    // the offset could carry it past a near or grazing light, which then shadowed itself); to a
    // sphere, just short of the sphere.
    vec3 ro = offset_ray(p, ng, wi);
    if (on_area) dist = dot(y - ro, nl) / dot(wi, nl) * (1.0 - 1e-4);
#ifdef HAS_SPHERE_LIGHT
    if (kind == LIGHT_SPHERE) {
        Light ls = SPHERE_LIGHT(l);
        vec3 oc = ro - ls.a.xyz;
        float bb = dot(oc, wi);
        dist = (-bb - sqrt(max(0.0, bb * bb - (dot(oc, oc) - ls.a.w * ls.a.w)))) * (1.0 - 1e-4);
    }
#endif
    float nol = dot(n, wi);
    vec3 fm, fg;
    brdf_eval(s, n, wo, wi, fm, fg);
    ok = ok && !(nol <= 0.0) && !(max3(fm + fg) <= 0.0);
    bool visible = !occluded(ro, wi, dist);
    // glsl/lib/shadow.glsl: the sample's light index, signed by whether it lights p
    lv.visibility = li >= 0 && li < MAX_SHADOW_CODE && delta_light ? float(li + 1) * (ok && visible ? 1.0 : -1.0) : 0.0;
    float w = pdf_light > 0.0 ? power_heuristic(pdf_light, brdf_pdf(s, n, wo, wi, p_glossy)) : 1.0;
    L_matte = ok && visible ? fm * nol * Li * w : vec3(0.0);
    L_glossy = ok && visible ? fg * nol * Li * w : vec3(0.0);
}
