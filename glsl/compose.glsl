// Stage 7, reconstruction: remodulate the (filtered) demodulated radiance with the
// factored BRDF's factors (eq. 7, 8), add emission, expose, tone map, encode sRGB
// (lib/remodulate.glsl, which the spatial RNLM shares where compose is folded into it).
// Without REMODULATE the path tracer's full estimate `radiance` is shown as it is.
// TO_RESOLVE: the linear colour goes to `composed`, which the antialiasing resolves into
// `color` and `display` (resolve.glsl).
// TONEMAP: the tone map's number (mgl_gi/tonemap.py; the curves are glsl/lib/tonemap.glsl).
#include "lib/tonemap.glsl"
#include "lib/remodulate.glsl"

uniform sampler2D u_radiance;
uniform sampler2D u_diffuse;
uniform sampler2D u_specular;

void shade(ivec2 pixel) {
#ifdef REMODULATE
    vec3 color = remodulated(pixel, texelFetch(u_diffuse, pixel, 0).rgb, texelFetch(u_specular, pixel, 0).rgb);
#else
    vec3 color = texelFetch(u_radiance, pixel, 0).rgb;
#endif
    store_colour(pixel, color);
}

#include "lib/entry.glsl"
