// The 3x3 geometry-aware box of the SSAO and SSDO second dispatches (ssao_blur.glsl,
// ssdo_blur.glsl; oracles: ssao.blur, ssdo.blur): the weighted mean of the centre and of
// the neighbours on its surface on the same side of the glossy threshold. Reads the
// G-buffer's position, normal and material (lib/gbuffer.glsl).
#include "lib/screen.glsl"
#include "lib/gbuffer.glsl"

// A neighbour's weight: on the pixel's own surface (its distance from the pixel's tangent
// plane, in pixel footprints fp) and facing the same way.
float surface_weight(vec3 n, vec3 p, float fp, vec3 nq, vec3 pq) {
    float plane = abs(dot(n, pq - p)) / fp;
    return exp(-plane * plane) * pow(max(dot(n, nq), 0.0), 16.0);
}

// Whether the pixel holds a surface of this side (glossy or matte; the sky never).
bool blur_side(ivec2 q, bool glossy) {
    return gbuffer_position4(q).w > 0.0 && (gbuffer_material(q).w > 0.5) == glossy;
}

// The mean of `src` (all four channels) around a pixel of the side; callers check blur_side first.
vec4 blur3x3(sampler2D src, ivec2 pixel, bool glossy) {
    vec4 pos = gbuffer_position4(pixel);
    vec3 n = gbuffer_normal4(pixel).xyz;
    float fp = pixel_footprint(view_depth(pos.xyz));
    vec4 sum = texelFetch(src, pixel, 0);
    float wsum = 1.0;
    for (int dy = -1; dy <= 1; ++dy)
        for (int dx = -1; dx <= 1; ++dx) {
            ivec2 q = pixel + ivec2(dx, dy);
            if ((dx == 0 && dy == 0) || !on_screen(q)) continue;
            vec4 pq = gbuffer_position4(q);
            if (pq.w <= 0.0 || (gbuffer_material(q).w > 0.5) != glossy) continue;
            float w = surface_weight(n, pos.xyz, fp, gbuffer_normal4(q).xyz, pq.xyz);
            sum += w * texelFetch(src, q, 0);
            wsum += w;
        }
    return sum / wsum;
}
