// Stage 5, SSAO, second dispatch (mgl_gi/passes/ssao.py runs it after ssao.glsl; oracle:
// mgl_gi/oracle/ssao.py, blur): the 3x3 geometry-aware box that removes the interleave
// pattern of ao_raw -> `ao`: the weighted mean of the centre and of the matte neighbours on
// its surface, a neighbour's weight exp(-(its distance from the pixel's tangent plane in
// pixel footprints)^2) max(n.n_q, 0)^16 (lib/blur3x3.glsl's surface_weight). Where ao_raw
// has no estimate (glossy pixels, the sky, long histories: -1) so has `ao`.
// Which pixels have one is ao_raw's sign (ssao.glsl writes -1 elsewhere), and a neighbour's
// plane distance is lib/screen.glsl's tap_plane from its stored depth: a neighbour is two
// fetches (ao_raw, the normal and depth texel), where lib/blur3x3.glsl's material test per
// neighbour (its object id, then the material table indexed per lane) made this dispatch
// 2.3x the cost of the sampling one at 1280x720 (tools/bench_frame.py, paper_room).
#define NORMAL_POWER_16 1      // normal_weight's four squarings
uniform sampler2D u_ao_raw;
#include "lib/screen.glsl"
#include "lib/gbuffer.glsl"
#include "lib/outputs.glsl"
OUTPUT(r32f, ao)

vec3 c_n;
TapPlane c_plane;
float c_sum, c_wsum;

// One neighbour at offset o, branch-free (off the screen, the sky or glossy: weight 0).
void blur_tap(ivec2 pixel, ivec2 o) {
    ivec2 q0 = pixel + o;
    ivec2 q = clamp(q0, ivec2(0), u_size - 1);
    float aq = texelFetch(u_ao_raw, q, 0).r;
    vec4 nq = texelFetch(u_normal, q, 0);                 // normal, and the view depth in |w|
    float plane = tap_plane_distance(c_plane, abs(nq.w) / u_depth_unit, o);
    float w = on_screen(q0) && aq >= 0.0 ? exp(-plane * plane) * normal_weight(dot(c_n, nq.xyz), 16.0) : 0.0;
    c_sum += w * aq;
    c_wsum += w;
}

void shade(ivec2 pixel) {
    float a0 = texelFetch(u_ao_raw, pixel, 0).r;
    vec4 pos = gbuffer_position4(pixel);
    c_n = gbuffer_normal4(pixel).xyz;
    c_plane = tap_plane(pixel, pos.xyz, c_n, 1, 1.0);
    c_sum = a0;
    c_wsum = 1.0;
    blur_tap(pixel, ivec2(-1, -1)); blur_tap(pixel, ivec2(0, -1)); blur_tap(pixel, ivec2(1, -1));
    blur_tap(pixel, ivec2(-1, 0));                                 blur_tap(pixel, ivec2(1, 0));
    blur_tap(pixel, ivec2(-1, 1));  blur_tap(pixel, ivec2(0, 1));  blur_tap(pixel, ivec2(1, 1));
    STORE(ao, pixel, vec4(a0 >= 0.0 ? c_sum / c_wsum : -1.0));
}

#include "lib/entry.glsl"
