// The factored BRDF of eq. 3: f = m (1 - F(wi))(1 - F(wo)) + g F, with
//   m: Lambert, albedo (1 - metallic) / pi,
//   g: GGX, D G / (4 |n.wi| |n.wo|), alpha = roughness^2, G = G1(wi) G1(wo) (separable Smith),
//   F: Schlick, F0 + (1 - F0)(1 - h.wo)^5, F0 = mix(specular, albedo, metallic);
//      F = 0 on surfaces without a specular lobe (specular = metallic = 0: pure Lambert).
// Below DELTA_ALPHA the glossy lobe is a perfect mirror (a delta lobe).
#include "lib/scene.glsl"

const float DELTA_ALPHA = 1e-3;

// (cos, sin) of the angle 2 pi u for u in [0, 1): one cosine, and the sine from it with the sign
// of the half turn, sqrt((1 - c)(1 + c)). On llvmpipe sin and cos are each a polynomial after a
// range reduction; this one measured 6% of the path tracer's CPU time at 1280x720 (its two
// directions of brdf_sample). The same angle to float32 rounding: the sine's absolute error is
// that of the cosine over the sine (at most ~1e-4 where |sin| < 1e-3).
vec2 unit_circle(float u) {
    float c = cos(2.0 * PI * u);
    return vec2(c, (u < 0.5 ? 1.0 : -1.0) * sqrt(max(0.0, (1.0 - c) * (1.0 + c))));
}

// The direction sin_t (cs.x t + cs.y b) + cos_t n of an orthonormal frame (t, b, n), with
// sin_t^2 + cos_t^2 = 1: a unit vector to float32 rounding, so not normalized again (measured 3%
// of the pass's CPU time for brdf_sample's two).
vec3 frame_direction(vec3 t, vec3 b, vec3 n, vec2 cs, float sin_t, float cos_t) {
    return t * (sin_t * cs.x) + b * (sin_t * cs.y) + n * cos_t;
}

vec3 surface_f0(Surface s) { return mix(vec3(s.specular), s.albedo, s.metallic); }
vec3 fresnel_schlick(vec3 f0, float cos_theta) {
    float k = 1.0 - clamp(cos_theta, 0.0, 1.0);
    float k2 = k * k;
    return f0 + (1.0 - f0) * (k2 * k2 * k);
}
// specular = 0 and metallic = 0 is pure Lambert (DESIGN.md): no specular lobe, F = 0.
// Schlick alone would still give F = (1 - cos)^5 there, which takes up to 5% of the
// light of a white "Lambert" surface at grazing angles (and breaks the furnace test).
bool has_specular_lobe(Surface s) { return s.specular > 0.0 || s.metallic > 0.0; }
vec3 surface_fresnel(Surface s, float cos_theta) {
#ifdef HAS_SPECULAR
    return has_specular_lobe(s) ? fresnel_schlick(surface_f0(s), cos_theta) : vec3(0.0);
#else
    return vec3(0.0);         // no material of the scene has a specular lobe
#endif
}
float ggx_alpha(Surface s) { return s.roughness * s.roughness; }
// NO_DELTA_MATERIAL (the path tracer's scene tables, mgl_gi/scene/codegen.py): no material of the
// scene is below DELTA_ALPHA, so the mirror's code folds away.
#ifdef NO_DELTA_MATERIAL
bool is_delta(Surface s) { return false; }
#else
bool is_delta(Surface s) { return ggx_alpha(s) < DELTA_ALPHA; }
#endif

float ggx_d(float noh, float a) {
    float a2 = a * a;
    float d = noh * noh * (a2 - 1.0) + 1.0;
    return a2 / (PI * d * d);
}

float smith_g1(float nov, float a) {
    float a2 = a * a;
    return 2.0 * nov / (nov + sqrt(a2 + (1.0 - a2) * nov * nov));
}

// The factors that eq. 7 and 8 take outside the sums, at the mirror direction ws
// (for which h = n): diffuse kd = (1 - F(ws))^2 albedo (1 - metallic), specular ks = F(ws).
// Radiance is stored divided by them (demodulated) and multiplied back in compose.
void demodulation_factors(Surface s, vec3 n, vec3 wo, out vec3 kd, out vec3 ks) {
    vec3 fs = surface_fresnel(s, dot(n, wo));
    kd = (1.0 - fs) * (1.0 - fs) * s.albedo * (1.0 - s.metallic);
#ifdef HAS_SPECULAR
    ks = fs;
#else
    ks = vec3(0.0);
#endif
}

// Probability of sampling the glossy lobe: its share of the reflected energy at ws.
float glossy_lobe_probability(Surface s, vec3 n, vec3 wo) {
#ifdef HAS_SPECULAR
    vec3 kd, ks;
    demodulation_factors(s, n, wo, kd, ks);
    float g = luminance(ks), m = luminance(kd);
    return g + m > 0.0 ? g / (g + m) : 0.0;
#else
    return 0.0;
#endif
}

// Both lobes of f for a pair of directions (n faces wo). f_glossy is 0 for a delta lobe.
// Here and below no early returns: the conditions select the results at the end (on llvmpipe each
// return is mask bookkeeping around what follows; lib/intersect.glsl).
void brdf_eval(Surface s, vec3 n, vec3 wo, vec3 wi, out vec3 f_matte, out vec3 f_glossy) {
    float nol = dot(n, wi), nov = dot(n, wo);
    bool ok = !(nol <= 0.0 || nov <= 0.0);
    // The (1 - F)^2 of eq. 3 is taken as (1 - F(n.wi)) (1 - F(n.wo)): equal to it at the
    // mirror direction ws, where eq. 7 factors it out (so demodulation is unchanged), and
    // reciprocal. With F(h.wo) in both places a smooth plastic reflected up to 1.24x the
    // light it received at grazing view (tests/test_physics.py's white furnace of the BRDF).
    vec3 fm = (1.0 - surface_fresnel(s, nol)) * (1.0 - surface_fresnel(s, nov)) * s.albedo * ((1.0 - s.metallic) * (1.0 / PI));
    f_matte = ok ? fm : vec3(0.0);
    f_glossy = vec3(0.0);
#ifdef HAS_SPECULAR
    vec3 h = normalize(wi + wo);
    vec3 F = surface_fresnel(s, dot(wo, h));
    float a = ggx_alpha(s);
    vec3 fg = F * (ggx_d(dot(n, h), a) * smith_g1(nol, a) * smith_g1(nov, a) / (4.0 * nol * nov));
    f_glossy = ok && !is_delta(s) ? fg : vec3(0.0);
#endif
}

// Solid-angle density of the one-sample mixture of the two lobes (the delta lobe excluded).
float brdf_pdf(Surface s, vec3 n, vec3 wo, vec3 wi, float p_glossy) {
    float nol = dot(n, wi);
    float pdf = (1.0 - p_glossy) * nol * (1.0 / PI);           // eq. 5
#ifdef HAS_SPECULAR
    vec3 h = normalize(wi + wo);
    float a = ggx_alpha(s);
    float pg = p_glossy * ggx_d(dot(n, h), a) * dot(n, h) / (4.0 * max(dot(wo, h), 1e-8));
    pdf = is_delta(s) ? pdf : pdf + pg;
#endif
    return nol <= 0.0 ? 0.0 : pdf;
}

struct BrdfSample {
    vec3 wi;
    vec3 weight_matte;   // f_matte |n.wi| / pdf
    vec3 weight_glossy;  // f_glossy |n.wi| / pdf
    float pdf;           // mixture density; 0 for the delta lobe
    bool delta;
};

// u.x picks the lobe, (u.y, u.z) the direction. Both lobes' directions are computed and one is
// selected (no branches); without HAS_SPECULAR (no material has a specular lobe: p_glossy = 0)
// only the matte one exists.
BrdfSample brdf_sample(Surface s, vec3 n, vec3 wo, vec4 u, float p_glossy) {
    BrdfSample bs;
    vec3 t, b;
    make_basis(n, t, b);
    vec2 cs = unit_circle(u.y);          // phi = 2 pi u.y, shared by both lobes
    float sin_t = sqrt(u.z), cos_t = sqrt(max(0.0, 1.0 - u.z));
    vec3 wi = frame_direction(t, b, n, cs, sin_t, cos_t);
    bool delta = false;
#ifdef HAS_SPECULAR
    bool glossy = u.x < p_glossy;
    delta = glossy && is_delta(s);
    float a = ggx_alpha(s);
    float cos2 = (1.0 - u.z) / (1.0 + (a * a - 1.0) * u.z);
    float gcos = sqrt(cos2), gsin = sqrt(max(0.0, 1.0 - cos2));
    vec3 h = frame_direction(t, b, n, cs, gsin, gcos);
    wi = delta ? reflect(-wo, n) : (glossy ? 2.0 * dot(wo, h) * h - wo : wi);
#endif
    bs.wi = wi;
    bs.delta = delta;
    float nol = dot(n, wi);
    bool up = !(nol <= 0.0);             // below the surface: the path ends
    float pdf = brdf_pdf(s, n, wo, wi, p_glossy);
    vec3 fm, fg;
    brdf_eval(s, n, wo, wi, fm, fg);
    bool ok = up && !(pdf <= 0.0);
    bs.pdf = delta || !up ? 0.0 : pdf;
    float r = nol / pdf;                 // one division for both lobes' weights
    bs.weight_matte = ok && !delta ? fm * r : vec3(0.0);
    bs.weight_glossy = ok && !delta ? fg * r : vec3(0.0);
#ifdef HAS_SPECULAR
    if (delta) bs.weight_glossy = surface_fresnel(s, dot(n, wo)) * (1.0 / p_glossy);
#endif
    return bs;
}
