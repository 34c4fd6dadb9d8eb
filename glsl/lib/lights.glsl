// Next-event estimation: one light picked uniformly, one point on it, one shadow ray.
// Hits on quad lights and sun discs found by BSDF sampling are weighted by the power
// heuristic against this strategy (light_pdf below), so nothing is counted twice.
#include "lib/intersect.glsl"
#include "lib/brdf.glsl"

float power_heuristic(float a, float b) {
    float a2 = a * a, b2 = b * b;
    return a2 + b2 > 0.0 ? a2 / (a2 + b2) : 0.0;
}

// Solid-angle density with which NEE would pick direction `wi` towards quad light `li`
// from `p`, given that the ray hit it at distance t with light normal n.
float quad_light_pdf(int li, vec3 wi, float t, vec3 n_light) {
    float cos_l = -dot(wi, n_light);
    if (cos_l <= 0.0) return 0.0;
    return t * t / (lights[li].c.w * cos_l) / float(u_num_lights);
}

// Radiance arriving along an escaping ray: the sky, and sun discs (MIS-weighted unless
// the ray came from a delta lobe or the camera, `pdf_brdf` = 0).
vec3 escaped_radiance(vec3 rd, float pdf_brdf) {
    vec3 L = u_env_radiance;
#ifdef HAS_SUN
    for (int i = 0; i < u_num_lights; ++i) {
        Light l = lights[i];
        if (l.info.x != LIGHT_SUN || l.b.x >= 1.0) continue;   // delta suns cannot be hit
        if (dot(rd, l.a.xyz) >= l.b.x) {
            float pdf_light = 1.0 / (l.b.y * float(u_num_lights));
            float w = pdf_brdf > 0.0 ? power_heuristic(pdf_brdf, pdf_light) : 1.0;
            L += w * l.radiance.rgb;
        }
    }
#endif
    return L;
}

// Direct light at p (normal n facing wo, geometric normal ng), split into the matte and
// glossy parts of the BRDF. `u`: x picks the light, (y, z) the point on it.
void direct_light(Surface s, vec3 p, vec3 n, vec3 ng, vec3 wo, float p_glossy, vec4 u,
                  out vec3 L_matte, out vec3 L_glossy) {
    L_matte = vec3(0.0);
    L_glossy = vec3(0.0);
    if (u_num_lights == 0) return;
    int li = min(int(u.x * float(u_num_lights)), u_num_lights - 1);
    Light l = lights[li];
    float select = 1.0 / float(u_num_lights);
    vec3 wi;
    float dist;
    vec3 Li;               // radiance (area, disc) or intensity-like term, already divided by the pdf
    float pdf_light = 0.0; // solid-angle pdf, 0 for delta lights (no MIS)
    if (l.info.x == LIGHT_QUAD) {
        vec3 y = l.a.xyz + u.y * l.b.xyz + u.z * l.c.xyz;
        vec3 d = y - p;
        float d2 = dot(d, d);
        dist = sqrt(d2);
        wi = d / dist;
        vec3 nl = normalize(cross(l.b.xyz, l.c.xyz));
        float cos_l = -dot(wi, nl);
        if (cos_l <= 0.0) return;                // one-sided emitter seen from behind
        pdf_light = select * d2 / (l.c.w * cos_l);
        Li = l.radiance.rgb / pdf_light;
        // The shadow ray runs from the offset origin to just short of where it meets the
        // light's plane from there: measured from p, the offset could carry it past a near or
        // grazing light, which then shadowed itself.
        vec3 ro = offset_ray(p, ng, wi);
        dist = dot(y - ro, nl) / dot(wi, nl) * (1.0 - 1e-4);
    } else if (l.info.x == LIGHT_POINT) {
        vec3 d = l.a.xyz - p;
        float d2 = dot(d, d);
        dist = sqrt(d2);
        wi = d / dist;
        Li = l.radiance.rgb / (d2 * select);
    } else {
        dist = INF;
        if (l.b.x >= 1.0) {                      // a delta sun: irradiance
            wi = l.a.xyz;
            Li = l.radiance.rgb / select;
        } else {                                 // a sun disc: uniform in its cone
            float cos_t = 1.0 - u.y * (1.0 - l.b.x);
            float sin_t = sqrt(max(0.0, 1.0 - cos_t * cos_t));
            float phi = 2.0 * PI * u.z;
            vec3 t, b;
            make_basis(l.a.xyz, t, b);
            wi = normalize(t * (sin_t * cos(phi)) + b * (sin_t * sin(phi)) + l.a.xyz * cos_t);
            pdf_light = select / l.b.y;
            Li = l.radiance.rgb / pdf_light;
        }
    }
    float nol = dot(n, wi);
    if (nol <= 0.0) return;
    vec3 fm, fg;
    brdf_eval(s, n, wo, wi, fm, fg);
    if (max3(fm + fg) <= 0.0) return;
    if (occluded(offset_ray(p, ng, wi), wi, dist)) return;
    float w = 1.0;
    if (pdf_light > 0.0) w = power_heuristic(pdf_light, brdf_pdf(s, n, wo, wi, p_glossy));
    L_matte = fm * nol * Li * w;
    L_glossy = fg * nol * Li * w;
}
