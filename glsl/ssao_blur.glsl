// Stage 5, SSAO, second dispatch (mgl_gi/passes/ssao.py runs it after ssao.glsl; oracle:
// mgl_gi/oracle/ssao.py, blur): the 3x3 geometry-aware box (lib/blur3x3.glsl) that removes
// the interleave pattern of ao_raw -> `ao`. Glossy pixels (SSDO's) and the sky get ao = 1.
uniform sampler2D u_ao_raw;
#include "lib/gbuffer.glsl"
#include "lib/outputs.glsl"
OUTPUT(r32f, ao)

#include "lib/blur3x3.glsl"

void shade(ivec2 pixel) {
    float ao = blur_side(pixel, false) ? blur3x3(u_ao_raw, pixel, false).r : 1.0;
    STORE(ao, pixel, vec4(ao));
}

#include "lib/entry.glsl"
