// Stage 6, screen-space directional occlusion on glossy surfaces (Ritschel, Grosch & Seidel
// 2009), with the directions taken along the specular lobe. Oracle: mgl_gi/oracle/ssdo.py.
// SAMPLES directions from GGX half-vector sampling around the mirror direction (a fixed
// golden-ratio point set, rotated per pixel by the 3x3 interleave); each is marched in
// STEPS steps (quadratic spacing) up to `u_radius` metres in screen space. A step behind
// the depth buffer (by less than `u_thickness`) and below the tangent plane of the surface
// seen at its pixel is an occluder: the direction brings that
// pixel's radiance, one indirect bounce, read from the previous frame's final `color` at
// the occluder's reprojected position (no previous frame: no estimate, do = 0). A direction that leaves
// the screen or the radius unoccluded brings the sky (u_env_radiance).
// do.rgb: the lobe's mean incoming radiance, an estimate of the demodulated specular;
// do.a: the unoccluded fraction. Non-glossy pixels and the sky get 0.
// -> do_raw. The second dispatch, ssdo_blur.glsl, filters it into `do`.
#include "lib/screen.glsl"
#include "lib/scene.glsl"
#include "lib/gbuffer.glsl"
#include "lib/outputs.glsl"

#ifndef SAMPLES
#define SAMPLES 8
#endif
#ifndef STEPS
#define STEPS 6
#endif

uniform sampler2D u_color_prev; // the previous frame's final colour (compose has not run yet)
uniform int u_have_prev;
uniform float u_radius;         // metres
uniform float u_thickness;      // metres: deeper than this behind the depth buffer is not a hit
uniform float u_bias;           // fraction of the radius
OUTPUT(rgba32f, do_raw)

// Radiance leaving the occluder seen at pixel q, from last frame's output.
vec3 occluder_radiance(ivec2 q) {
    int id = int(gbuffer_object_id(q) + 0.5);
    vec3 w = gbuffer_position4(q).xyz - object_velocity(id);
    ivec2 pq = ivec2(floor(project_previous(w - u_prev_cam_pos)));
    return on_screen(pq) ? texelFetch(u_color_prev, pq, 0).rgb : vec3(0.0);
}

void shade(ivec2 pixel) {
    vec4 pos = gbuffer_position4(pixel);
    vec4 mat = gbuffer_material(pixel);
    // No previous frame: the bounce is unknown, and sky visibility alone is a poor guide
    // (measured: it raised the first frame's error), so there is no estimate (0: not used).
    if (pos.w <= 0.0 || mat.w <= 0.5 || u_have_prev == 0) {
        STORE(do_raw, pixel, vec4(0.0));
        return;
    }
    vec3 p = pos.xyz;
    vec3 n = gbuffer_normal4(pixel).xyz;
    vec3 wo = normalize(u_cam_pos - p);
    vec3 t, b;
    make_basis(n, t, b);
    float a = max(mat.x * mat.x, 1e-3);        // GGX alpha; a mirror samples the mirror direction
    float phi0 = interleave_angle(pixel);
    vec3 origin = p + n * (u_bias * u_radius);
    vec3 sum = vec3(0.0);
    float count = 0.0, open = 0.0;
    for (int k = 0; k < SAMPLES; ++k) {
        float u1 = fract((float(k) + 0.5) * 0.61803398875), u2 = (float(k) + 0.5) / float(SAMPLES);
        float phi = 2.0 * PI * u1 + phi0;
        float cos2 = (1.0 - u2) / (1.0 + (a * a - 1.0) * u2);
        float cos_t = sqrt(cos2), sin_t = sqrt(max(0.0, 1.0 - cos2));
        vec3 h = t * (sin_t * cos(phi)) + b * (sin_t * sin(phi)) + n * cos_t;
        vec3 wi = 2.0 * dot(wo, h) * h - wo;
        if (dot(wi, n) <= 0.0) continue;        // below the horizon: no contribution
        vec3 L = u_env_radiance;
        bool hit = false;
        for (int s = 1; s <= STEPS; ++s) {
            float f = float(s) / float(STEPS);
            vec3 x = origin + wi * (u_radius * f * f);
            ivec2 q = ivec2(floor(project_current(x)));
            if (!on_screen(q)) break;
            float dq = gbuffer_depth(q);
            float zx = view_depth(x);
            // Behind the depth buffer, not too far behind, and below the tangent plane of the
            // surface seen there: at grazing angles one pixel spans a long depth range, and a
            // depth test alone would find the surface itself in front of the ray.
            if (dq > 0.0 && zx > dq && zx - dq < u_thickness &&
                dot(gbuffer_normal4(q).xyz, x - gbuffer_position4(q).xyz) < 0.0) {
                L = occluder_radiance(q);
                hit = true;
                break;
            }
        }
        sum += L;
        count += 1.0;
        open += hit ? 0.0 : 1.0;
    }
    STORE(do_raw, pixel, count > 0.0 ? vec4(sum / count, open / count) : vec4(0.0));
}

#include "lib/entry.glsl"
