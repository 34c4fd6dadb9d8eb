// The viewer's blit (mgl_gi/window/blit.py): draws one pool buffer into the window with a
// full-screen triangle, mapped to colours by u_mode (mgl_gi/window/views.py's MODE_*).
// Linear views get the exposure and the tone map of compose.glsl (lib/tonemap.glsl), so a
// linear view looks like the beauty. Compiled twice, with VERTEX_STAGE and FRAGMENT_STAGE.
#ifdef VERTEX_STAGE
out vec2 v_uv;                 // 0..1 across the viewport, y up
void main() {
    vec2 p = vec2((gl_VertexID << 1) & 2, gl_VertexID & 2);
    v_uv = p;
    gl_Position = vec4(p * 2.0 - 1.0, 0.0, 1.0);
}
#endif

#ifdef FRAGMENT_STAGE
#include "lib/tonemap.glsl"

uniform sampler2D u_image;
uniform int u_mode;
uniform int u_tonemap;         // TONEMAP_* (mgl_gi/tonemap.py's ids)
uniform float u_gain;          // exp2(exposure) for exposed views, else 1
uniform float u_scale;         // value shown as white (scalar views), metres of depth
in vec2 v_uv;
out vec4 frag;

bool finite(vec3 v) { return !any(isnan(v)) && !any(isinf(v)); }

void main() {
    ivec2 size = textureSize(u_image, 0);
    // Buffers keep row 0 at the top; the viewport's y goes up. Not gl_FragCoord: Mesa (llvmpipe,
    // GLX) keeps the window's flipped y for it after drawing to the window, in framebuffers too.
    ivec2 texel = clamp(ivec2(floor(vec2(v_uv.x, 1.0 - v_uv.y) * vec2(size))), ivec2(0), size - 1);
    vec4 t = texelFetch(u_image, texel, 0);
    vec3 c;
    if (u_mode == 0) {                       // already tone-mapped sRGB (the beauty)
        c = t.rgb;
    } else if (u_mode == 1) {                // linear radiance or colour
        // lib/tonemap.glsl's display_value, with the gain as the exposure: its 1e6 clamp keeps
        // ACES finite (it squares its input), as compose's display
        c = finite(t.rgb) ? display_value(max(t.rgb, vec3(0.0)), log2(u_gain), u_tonemap).rgb : vec3(1.0, 0.0, 1.0);
    } else if (u_mode == 2) {                // unit vectors
        c = t.xyz * 0.5 + 0.5;
    } else if (u_mode == 3) {                // view depth: near bright, far dark, sky black
        c = vec3(t.r > 0.0 ? exp(-t.r / u_scale) : 0.0);
    } else if (u_mode == 4) {                // 0..scale as black..white
        c = vec3(clamp(t.r / u_scale, 0.0, 1.0));
    } else {                                 // signed 2-vectors: red +x, green +y
        c = vec3(clamp(0.5 + 0.5 * t.xy / u_scale, 0.0, 1.0), 0.5);
    }
    frag = vec4(c, 1.0);
}
#endif
