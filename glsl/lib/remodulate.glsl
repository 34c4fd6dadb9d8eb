// Compose's colour (stage 7; oracle: mgl_gi/oracle/compose.py), for the stages that write it:
// compose.glsl, and rnlm_spatial.glsl where compose is folded into the spatial filter's output
// (COMPOSE: mgl_gi/pipeline.py select_passes). The demodulated radiance is multiplied back by
// the factored BRDF's factors (eq. 7, 8), emission added; a non-finite colour becomes 0,
// negative channels 0. TO_RESOLVE: the linear colour goes to `composed`, which the
// antialiasing resolves into `color` and `display` (resolve.glsl); else `color` and its
// tone-mapped `display` (TONEMAP: the tone map's number, mgl_gi/tonemap.py).
#include "lib/brdf.glsl"
#include "lib/camera.glsl"
#include "lib/tonemap.glsl"
#include "lib/gbuffer.glsl"
#include "lib/outputs.glsl"

#ifndef TONEMAP
#define TONEMAP TONEMAP_CLAMP
#endif

uniform float u_exposure;      // stops
uniform sampler2D u_emission;

#ifdef TO_RESOLVE
OUTPUT(rgba32f, composed)
#else
OUTPUT(rgba32f, color)
OUTPUT(rgba8, display)
#endif

// emission + kd diffuse + ks specular on a surface, the emission alone on the sky.
vec3 remodulated(ivec2 pixel, vec3 diffuse, vec3 specular) {
    vec3 color = texelFetch(u_emission, pixel, 0).rgb;
    if (gbuffer_depth(pixel) > 0.0) {               // a surface, not the sky
        Surface s = gbuffer_surface(pixel);
        vec3 kd, ks;
        demodulation_factors(s, gbuffer_normal4(pixel).xyz, gbuffer_view_direction(pixel), kd, ks);
        color += kd * diffuse;
#ifdef HAS_SPECULAR
        color += ks * specular;
#endif
    }
    return color;
}

// The pixel's colour written where the frame graph wants it (once per path through shade()).
void store_colour(ivec2 pixel, vec3 color) {
    if (!all_finite(color)) color = vec3(0.0);
    color = max(color, vec3(0.0));
#ifdef TO_RESOLVE
    STORE(composed, pixel, vec4(color, 1.0));       // the antialiasing (resolve.glsl) shows it
#else
    STORE(color, pixel, vec4(color, 1.0));
    STORE(display, pixel, display_value(color, u_exposure, TONEMAP));
#endif
}
