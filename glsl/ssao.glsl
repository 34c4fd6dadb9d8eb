// Stage 5, screen-space ambient occlusion on matte surfaces (Mittring 2007; normal-oriented
// hemisphere as in Bavoil & Sainz), 3x3 filtered. Oracle: mgl_gi/oracle/ssao.py.
// SAMPLES points in the hemisphere around the normal, at up to `u_radius` metres, from a
// fixed golden-angle spiral (cosine distributed, denser near the point) rotated per pixel
// by the 3x3 interleave; a sample is occluded when the depth buffer at its pixel is in
// front of it by more than the bias, weighted by a range check so that distant geometry
// in front does not count, and the sample must lie below the tangent plane of the surface
// seen at its pixel. ao = 1 - occluded fraction (1: open, 0: closed).
// Computed only where it is used: rnlm_spatial rescales by the AO ratio with the strength
// 1 / (1 + n / guide_history), n the diffuse history length (this frame's, after
// rnlm_temporal), so a pixel whose history is u_max_history frames or longer gets none (-1).
// Measured (tools/probe_pass_variants.py --set ssao.enabled=true, 640x360, medians of 9): this
// pass 0.75x on a still view (cornell_sphere_light, frame 11: 83.9 against 112.0 ms), 0.99x
// along paper_room's path (frame 10: 88.1 against 87.4: the short histories are scattered, 85%
// of the 4x4 blocks hold one, and a block runs the loop if one lane does; a loop of `count`
// iterations, 0 on a long history, instead of the early return: 0.985x there, 1.06x on the
// still view); the error is the same to 1e-5 (tools/compare_error.py, the four sweep scenes).
// -> ao_raw; glossy pixels (SSDO's), the sky and the long histories get -1 (no estimate: the
// second dispatch, ssao_blur.glsl, which filters it into `ao`, reads that from the sign).
#include "lib/screen.glsl"
#include "lib/gbuffer.glsl"
#include "lib/outputs.glsl"
#include "lib/packed.glsl"

#ifndef SAMPLES
#define SAMPLES 8
#endif

const float GOLDEN_ANGLE = 2.39996323;

uniform float u_radius;        // metres
uniform float u_bias;          // fraction of the radius
uniform float u_max_history;   // frames: no estimate where the diffuse history is this long
uniform usampler2D u_history_lobes;   // this frame's temporal RNLM state; lo.a: the diffuse history length
OUTPUT(r32f, ao_raw)

void shade(ivec2 pixel) {
    vec4 pos = gbuffer_position4(pixel);
    if (pos.w <= 0.0 || gbuffer_material(pixel).w > 0.5 ||
        unpack_lo(texelFetch(u_history_lobes, pixel, 0)).a >= u_max_history) {
        STORE(ao_raw, pixel, vec4(-1.0));
        return;
    }
    vec3 p = pos.xyz;
    vec3 n = gbuffer_normal4(pixel).xyz;
    vec3 t, b;
    make_basis(n, t, b);
    float zp = view_depth(p);
    float phi0 = interleave_angle(pixel);
    float occ = 0.0;
    for (int k = 0; k < SAMPLES; ++k) {
        float u = (float(k) + 0.5) / float(SAMPLES);
        float r = sqrt(u), phi = float(k) * GOLDEN_ANGLE + phi0;
        vec3 dir = vec3(r * cos(phi), r * sin(phi), sqrt(1.0 - u));
        vec3 s = p + u_radius * mix(0.2, 1.0, u) * (t * dir.x + b * dir.y + n * dir.z);
        ivec2 q = ivec2(floor(project_current(s)));
        if (!on_screen(q)) continue;
        float dq = gbuffer_depth(q);
        if (dq <= 0.0) continue;                    // the sky occludes nothing
        // In front of the sample, and the sample below the tangent plane of what is seen there
        // (a depth test alone finds false occluders at grazing angles, see ssdo.glsl).
        if (dq < view_depth(s) - u_bias * u_radius &&
            dot(gbuffer_normal4(q).xyz, s - gbuffer_position4(q).xyz) < 0.0)
            occ += smoothstep(0.0, 1.0, u_radius / max(abs(zp - dq), 1e-6));
    }
    STORE(ao_raw, pixel, vec4(1.0 - occ / float(SAMPLES)));
}

#include "lib/entry.glsl"
