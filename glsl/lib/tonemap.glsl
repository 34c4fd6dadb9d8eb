// The tone maps and the sRGB encoding, written once for compose.glsl, resolve.glsl and the viewer's
// blit.glsl. The numbers are mgl_gi/tonemap.py's table (TONEMAPS[name].id; tests check
// that they agree and render each against the NumPy oracle).
const int TONEMAP_CLAMP = 0;
const int TONEMAP_REINHARD = 1;
const int TONEMAP_ACES = 2;     // Narkowicz's fit of the ACES filmic curve

vec3 tonemap(vec3 x, int op) {
    if (op == TONEMAP_REINHARD) return x / (1.0 + x);
    if (op == TONEMAP_ACES) return clamp((x * (2.51 * x + 0.03)) / (x * (2.43 * x + 0.59) + 0.14), 0.0, 1.0);
    return clamp(x, 0.0, 1.0);
}

vec3 srgb_encode(vec3 c) {
    c = clamp(c, 0.0, 1.0);
    return mix(12.92 * c, 1.055 * pow(c, vec3(1.0 / 2.4)) - 0.055, step(vec3(0.0031308), c));
}

// The displayed value of a linear colour (>= 0, finite): exposed, clamped as
// io.to_display_u8 does, so every tone map stays finite (ACES squares its input: float32
// overflows above ~1.8e19 and NaN showed black; Reinhard divides inf by inf), tone mapped,
// sRGB-encoded.
vec4 display_value(vec3 color, float exposure, int op) {
    vec3 exposed = min(color * exp2(exposure), vec3(1e6));
    return vec4(srgb_encode(tonemap(exposed, op)), 1.0);
}
