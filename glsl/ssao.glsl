// Stage 5, screen-space ambient occlusion on matte surfaces (Mittring 2007; normal-oriented
// hemisphere as in Bavoil & Sainz), 3x3 filtered. Oracle: mgl_gi/oracle/ssao.py.
// SAMPLES points in the hemisphere around the normal, at up to `u_radius` metres, from a
// fixed golden-angle spiral (cosine distributed, denser near the point) rotated per pixel
// by the 3x3 interleave; a sample is occluded when the depth buffer at its pixel is in
// front of it by more than the bias, weighted by a range check so that distant geometry
// in front does not count, and the sample must lie below the tangent plane of the surface
// seen at its pixel. ao = 1 - occluded fraction (1: open, 0: closed).
// -> ao_raw; glossy pixels (SSDO's) and the sky get -1 (not matte: the second dispatch,
// ssao_blur.glsl, which filters it into `ao`, reads the side from the sign).
#include "lib/screen.glsl"
#include "lib/gbuffer.glsl"
#include "lib/outputs.glsl"

#ifndef SAMPLES
#define SAMPLES 8
#endif

const float GOLDEN_ANGLE = 2.39996323;

uniform float u_radius;        // metres
uniform float u_bias;          // fraction of the radius
OUTPUT(r32f, ao_raw)

void shade(ivec2 pixel) {
    vec4 pos = gbuffer_position4(pixel);
    if (pos.w <= 0.0 || gbuffer_material(pixel).w > 0.5) {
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
