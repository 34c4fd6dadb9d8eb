// Stage 7, reconstruction: remodulate the (filtered) demodulated radiance with the
// factored BRDF's factors (eq. 7, 8), add emission, expose, tone map, encode sRGB.
// Without REMODULATE the path tracer's full estimate `radiance` is shown as it is.
// TO_RESOLVE: the linear colour goes to `composed`, which the antialiasing resolves into
// `color` and `display` (resolve.glsl).
// TONEMAP: the tone map's number (mgl_gi/tonemap.py; the curves are glsl/lib/tonemap.glsl).
#include "lib/brdf.glsl"
#include "lib/camera.glsl"
#include "lib/tonemap.glsl"
#include "lib/gbuffer.glsl"
#include "lib/outputs.glsl"

#ifndef TONEMAP
#define TONEMAP TONEMAP_CLAMP
#endif

uniform float u_exposure;      // stops
uniform sampler2D u_radiance;
uniform sampler2D u_emission;
uniform sampler2D u_diffuse;
uniform sampler2D u_specular;

#ifdef TO_RESOLVE
OUTPUT(rgba32f, composed)
#else
OUTPUT(rgba32f, color)
OUTPUT(rgba8, display)
#endif

void shade(ivec2 pixel) {
#ifdef REMODULATE
    vec3 color = texelFetch(u_emission, pixel, 0).rgb;
    if (gbuffer_depth(pixel) > 0.0) {               // a surface, not the sky
        Surface s = gbuffer_surface(pixel);
        vec3 kd, ks;
        demodulation_factors(s, gbuffer_normal4(pixel).xyz, gbuffer_view_direction(pixel), kd, ks);
        color += kd * texelFetch(u_diffuse, pixel, 0).rgb;
#ifdef HAS_SPECULAR
        color += ks * texelFetch(u_specular, pixel, 0).rgb;
#endif
    }
#else
    vec3 color = texelFetch(u_radiance, pixel, 0).rgb;
#endif
    if (!all_finite(color)) color = vec3(0.0);
    color = max(color, vec3(0.0));
#ifdef TO_RESOLVE
    STORE(composed, pixel, vec4(color, 1.0));       // the antialiasing (resolve.glsl) shows it
#else
    STORE(color, pixel, vec4(color, 1.0));
    STORE(display, pixel, display_value(color, u_exposure, TONEMAP));
#endif
}

#include "lib/entry.glsl"
