// Stage 2, path trace: u_samples samples per pixel per dispatch, `u_bounces` scattering events,
// next-event estimation with MIS over every emitter (lib/lights.glsl), the factored BRDF (eq. 3)
// sampled per lobe (eq. 5, GGX).
// Radiance reflected at the primary hit is split by the lobe that the first scattering
// chose and stored demodulated (eq. 7, 8): diffuse / kd, specular / ks (lib/brdf.glsl);
// specular.w holds sample 0's reflection distance (see reflection_t), diffuse.w its shadow code:
// the primary vertex's NEE sample's delta-light visibility (lib/shadow.glsl), for the filters.
// `radiance` is the full estimate, remodulated per sample (WRITE_RADIANCE: where it is read).
// Variants: PRIMARY_FROM_GBUFFER starts from the prepass (its film points); JITTER traces its
// own primary ray through a random point of the pixel (a box filter, for references).
// A dispatch adds samples u_sample .. u_sample + u_samples - 1 of the frame: the first writes their
// mean, a later one (ACCUMULATE: more samples than one dispatch takes) blends its mean in.
// Their random numbers are those of sample indices u_sample_offset + u_sample + i: the offset is
// 0 for the frame's own render and k * spp for the k-th warm-up render of a still frame.
// BLUE_NOISE: the first BSDF sample's direction is blue-noise dithered across pixels
// (lib/rng.glsl blue_noise_2d, mgl_gi/blue_noise.py), the rest independent.
#include "lib/lights.glsl"
#include "lib/camera.glsl"
#include "lib/rng.glsl"
#include "lib/gbuffer.glsl"
#include "lib/outputs.glsl"

uniform int u_bounces;
uniform uint u_sample;         // the frame's first sample in this dispatch
uniform int u_samples;         // how many this dispatch adds (the pass's SAMPLES_PER_DISPATCH at most)
uniform uint u_sample_offset;  // the render's first sample index (FrameContext.sample_offset)
const float SKY_DISTANCE = 1e4;    // specular.w of a reflection that escaped (metres; half floats hold it)

#ifdef PRIMARY_FROM_GBUFFER
#ifdef HAS_MESH
uniform sampler2D u_geo_normal;    // smooth mesh normals shade; the geometric normal offsets rays
#endif
#endif

const float HALF_MAX = 65504.0;     // the largest finite half float

vec3 finite_or_zero(vec3 v) { return all_finite(v) ? v : vec3(0.0); }  // an overflow must not reach the buffers

#ifdef ACCUMULATE
// A later dispatch of the frame's samples: read-modify-write images (the running mean).
layout(RADIANCE_FORMAT) uniform image2D img_diffuse;
layout(RADIANCE_FORMAT) uniform image2D img_specular;
layout(rgba16f) uniform image2D img_emission;
#ifdef WRITE_RADIANCE
layout(RADIANCE_FORMAT) uniform image2D img_radiance;
#endif

// A macro, as images cannot be passed to functions with their format qualifier.
#define accumulate(name, pixel, value) { \
        vec3 v_ = mix(imageLoad(img_##name, pixel).rgb, value, float(u_samples) / float(u_sample + uint(u_samples))); \
        imageStore(img_##name, pixel, vec4(v_, 1.0)); }
// ... keeping `.w` (the specular buffer's reflection distance: the first dispatch's sample 0)
#define accumulate_w(name, pixel, value, w_) { \
        vec4 o_ = imageLoad(img_##name, pixel); \
        imageStore(img_##name, pixel, vec4(mix(o_.rgb, value, float(u_samples) / float(u_sample + uint(u_samples))), o_.w)); }
#else
// The first dispatch: plain outputs (lib/outputs.glsl: colour attachments on the fragment entry).
OUTPUT(RADIANCE_FORMAT, diffuse)
OUTPUT(RADIANCE_FORMAT, specular)
OUTPUT(rgba16f, emission)
#ifdef WRITE_RADIANCE
OUTPUT(RADIANCE_FORMAT, radiance)
#endif
#define accumulate(name, pixel, value) STORE(name, pixel, vec4(value, 1.0))
#define accumulate_w(name, pixel, value, w_) STORE(name, pixel, vec4(value, w_))
#endif

vec3 demodulate(vec3 v, vec3 factor) {
    return vec3(factor.r > 1e-8 ? v.r / factor.r : 0.0, factor.g > 1e-8 ? v.g / factor.g : 0.0,
                factor.b > 1e-8 ? v.b / factor.b : 0.0);
}

// One sample of the pixel: its four estimates (not demodulated: radiance; demodulated: the rest).
void path_sample(ivec2 pixel, uint sample_index, out vec3 out_diffuse, out vec3 out_specular, out vec3 out_emission,
                 out vec3 out_radiance, out float out_reflection_t, out float out_visibility) {
#ifdef JITTER
    vec2 film = vec2(pixel) + rand4(pixel, sample_index, 0u).xy;
#else
    vec2 film = film_point(pixel);      // the G-buffer's (the frame's subpixel jitter)
#endif
    vec3 rd = camera_ray(film);
#ifdef PRIMARY_FROM_GBUFFER
    int obj = int(gbuffer_object_id(pixel));
    vec3 p = gbuffer_position4(pixel).xyz;
    vec4 nf = gbuffer_normal4(pixel);
    vec3 n = nf.xyz, ng = nf.xyz;
    bool front = nf.w > 0.0;
#ifdef HAS_MESH
    ng = texelFetch(u_geo_normal, pixel, 0).xyz;
#endif
#else
    Hit h = trace_scene(u_cam_pos, rd, INF, false);
    int obj = h.object;
    vec3 p = u_cam_pos + h.t * rd;
    bool front = dot(rd, h.normal) < 0.0;
    vec3 ng = h.normal, n = front ? h.normal : -h.normal;
#ifdef HAS_MESH
    n = facing_shading_normal(h, n, -rd);
#endif
#endif
    if (obj < 0) {
        vec3 sky = escaped_radiance(rd, 0.0, u_cam_pos, -rd, 0.0);
        out_diffuse = vec3(0.0);
        out_specular = vec3(0.0);
        out_emission = sky;
        out_radiance = sky;
        out_reflection_t = 0.0;
        out_visibility = 0.0;
        return;
    }
#ifdef PRIMARY_FROM_GBUFFER
#ifdef HAS_MESH
    Surface s = surface_of_material(gbuffer_material_index(pixel));   // a mesh part's material
#ifdef HAS_TEXTURES
    s.albedo = gbuffer_albedo(pixel);     // the prepass's textured base colour
#endif
#else
    Surface s = surface_of(obj);
#endif
#else
    Surface s = surface_at(h);
#endif
    vec3 wo = -rd;
    vec3 emission = front ? s.emission : vec3(0.0);
    vec3 kd, ks;
    demodulation_factors(s, n, wo, kd, ks);

    // Without HAS_SPECULAR (no material has a specular lobe) the glossy lobe is 0 everywhere: one
    // throughput and one sum (beta_d = 1 at the first event, so the first-event split is a product).
    vec3 acc_d = vec3(0.0), beta_d = vec3(1.0);
#ifdef HAS_SPECULAR
    vec3 acc_g = vec3(0.0), beta_g = vec3(1.0);
#else
    const vec3 acc_g = vec3(0.0);
#endif
    // The distance to what the first glossy bounce hit (SKY_DISTANCE when it escaped; 0 when
    // the first scattering picked the matte lobe or ended): specular.w, the temporal RNLM's
    // virtual motion of reflections.
    float reflection_t = 0.0;
    float visibility = 0.0;
    // The bound is tested at the bottom (u_bounces > 0 above: a uniform): on llvmpipe a loop
    // whose condition is tested at its top runs its body once more, every lane masked off,
    // after the condition turns false (measured: 17% of the pass's CPU time at 4 bounces).
#ifdef BLUE_NOISE
    // fetched once, selected at k = 0
    vec2 first_direction = blue_noise_2d(pixel, blue_noise_index(u_frame, sample_index));
#endif
    for (int k = 0; u_bounces > 0; ++k) {
        float pg = glossy_lobe_probability(s, n, wo);
        vec3 lm, lg;
        LightVertex lv;        // NEE at (p, n), for the MIS weights of this vertex's BSDF ray
#if defined(LIGHT_SELECT_POWER) || defined(HAS_MESH_LIGHT)
        vec4 v = rand4(pixel, sample_index, 33u + uint(k));       // the extra light stream (lib/rng.glsl)
#else
        vec4 v = vec4(0.0);
#endif
        direct_light(s, p, n, ng, wo, pg, rand4(pixel, sample_index, 1u + 2u * uint(k)), v, lm, lg, lv);
        visibility = k == 0 ? lv.visibility : visibility;
        // Selects rather than branches inside the loop (on llvmpipe a branch costs both sides).
#ifdef HAS_SPECULAR
        bool first = k == 0;
        acc_d += first ? lm : beta_d * (lm + lg);
        acc_g += first ? lg : beta_g * (lm + lg);
#else
        acc_d += beta_d * lm;
#endif

        vec4 u_bsdf = rand4(pixel, sample_index, 2u + 2u * uint(k));
#ifdef BLUE_NOISE
        u_bsdf.yz = k == 0 ? first_direction : u_bsdf.yz;
#endif
        BrdfSample bs = brdf_sample(s, n, wo, u_bsdf, pg);
#ifdef HAS_SPECULAR
        vec3 w_sum = bs.weight_matte + bs.weight_glossy;
        beta_d = first ? bs.weight_matte : beta_d * w_sum;
        beta_g = first ? bs.weight_glossy : beta_g * w_sum;
        if (max3(beta_d + beta_g) <= 0.0) break;
#else
        beta_d *= bs.weight_matte;
        if (max3(beta_d) <= 0.0) break;
#endif

        vec3 ro = offset_ray(p, ng, bs.wi);
        Hit next = trace_scene(ro, bs.wi, INF, false);
#ifdef HAS_SPECULAR
        reflection_t = k == 0 && u_bsdf.x < pg ? (next.object < 0 ? SKY_DISTANCE : next.t) : reflection_t;
#endif
        float pdf_b = bs.delta ? 0.0 : bs.pdf;
        if (next.object < 0) {
            vec3 le = escaped_radiance(bs.wi, pdf_b, p, n, lv.select_total);
            acc_d += beta_d * le;
#ifdef HAS_SPECULAR
            acc_g += beta_g * le;
#endif
            break;
        }
        Surface s2 = surface_at(next);
        bool front2 = dot(bs.wi, next.normal) < 0.0;
        bool lit = front2 && max3(s2.emission) > 0.0;
        int li = object_light(next.object);
        float w = li >= 0 && pdf_b > 0.0 ? power_heuristic(pdf_b, light_hit_pdf(li, p, n, lv, bs.wi, next.t,
                                                                                next.normal)) : 1.0;
        acc_d = lit ? acc_d + beta_d * s2.emission * w : acc_d;
#ifdef HAS_SPECULAR
        acc_g = lit ? acc_g + beta_g * s2.emission * w : acc_g;
#endif
        p = ro + next.t * bs.wi;
        ng = next.normal;
        n = front2 ? next.normal : -next.normal;
#ifdef HAS_MESH
        n = facing_shading_normal(next, n, -bs.wi);
#endif
        wo = -bs.wi;
        s = s2;
        if (k + 1 >= u_bounces) break;
    }
    out_diffuse = demodulate(acc_d, kd);
    out_specular = demodulate(acc_g, ks);
    out_emission = emission;
    out_radiance = emission + acc_d + acc_g;
    out_reflection_t = reflection_t;
    out_visibility = visibility;
}

// This dispatch's samples of the pixel, each estimate's non-finite samples taken as 0, averaged
// and written once (the first dispatch) or blended into the frame's mean so far (ACCUMULATE).
// SAMPLE_LOOP: more than one sample in this dispatch (one sample alone compiles without the loop:
// on llvmpipe the loop around the path's own loop cost 20% at 1 spp), its bound tested at the
// bottom as the bounces' (u_samples >= 1).
void shade(ivec2 pixel) {
    vec3 sum_d = vec3(0.0), sum_s = vec3(0.0), sum_e = vec3(0.0), sum_r = vec3(0.0);
    float visibility = 0.0;
    float reflection_t = 0.0;      // this dispatch's first sample's (the frame's sample 0 in the first)
#ifdef SAMPLE_LOOP
    for (int i = 0; ; ++i) {
#else
    { int i = 0;
#endif
        vec3 d, sp, e, r;
        float t, vis;
        path_sample(pixel, u_sample_offset + u_sample + uint(i), d, sp, e, r, t, vis);
        visibility = i == 0 ? vis : visibility;
        reflection_t = i == 0 ? t : reflection_t;
        sum_d += finite_or_zero(d);
        sum_s += finite_or_zero(sp);
        sum_e += finite_or_zero(e);
        sum_r += finite_or_zero(r);
#ifdef SAMPLE_LOOP
        if (i + 1 >= u_samples) break;
#endif
    }
    float n = float(u_samples);
    accumulate_w(diffuse, pixel, sum_d / n, visibility);
    accumulate_w(specular, pixel, sum_s / n, reflection_t);
    // emission is stored in rgba16f (its one reader, compose, adds it once): rounded to nearest
    // (lib/common.glsl half_round: llvmpipe's conversion truncates, a 2^-10 bias downwards that
    // moved the sweep's FLIP by 0.5% through the sky; a GPU's rounds to nearest: both store the
    // same) and clamped to half's largest value, as a sun disc seen directly may exceed it (inf
    // would reach the colour; half_round passes an inf through, hence the min)
    accumulate(emission, pixel, min(half_round(sum_e / n), vec3(HALF_MAX)));
#ifdef WRITE_RADIANCE
    accumulate(radiance, pixel, sum_r / n);
#endif
}

#include "lib/entry.glsl"
