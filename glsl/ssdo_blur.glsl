// Stage 6, SSDO, second dispatch (mgl_gi/passes/ssdo.py runs it after ssdo.glsl; oracle:
// mgl_gi/oracle/ssdo.py, blur): the 3x3 geometry-aware box (lib/blur3x3.glsl) over do_raw
// -> `do`. Matte pixels and the sky get 0.
uniform sampler2D u_do_raw;
#include "lib/gbuffer.glsl"
#include "lib/outputs.glsl"
OUTPUT(rgba32f, do)

#include "lib/blur3x3.glsl"

void shade(ivec2 pixel) {
    STORE(do, pixel, blur_side(pixel, true) ? blur3x3(u_do_raw, pixel, true) : vec4(0.0));
}

#include "lib/entry.glsl"
