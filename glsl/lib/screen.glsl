// Screen-space helpers of the reconstruction passes (rnlm_*, ssao, ssdo): projection into
// the current camera, the world size of a pixel, input sanitising, the 3x3 interleave.
// The oracles (mgl_gi/oracle/screen.py) implement the same formulas.
#include "lib/common.glsl"
#include "lib/camera.glsl"

// Where a world point lands in the current image, in pixels (x right, y down);
// far off screen when it is behind the camera.
vec2 project_current(vec3 world) {
    vec3 d = world - u_cam_pos;
    float aspect = float(u_size.x) / float(u_size.y);
    float z = dot(d, u_cam_forward);
    if (z <= 1e-6) return vec2(-1e6);
    float sx = dot(d, u_cam_right) / (z * u_tan_half_fov * aspect);
    float sy = dot(d, u_cam_up) / (z * u_tan_half_fov);
    return vec2((sx + 1.0) * 0.5 * float(u_size.x), (1.0 - sy) * 0.5 * float(u_size.y));
}

float view_depth(vec3 world) { return dot(world - u_cam_pos, u_cam_forward); }

// World-space height of one pixel at view depth z (the pixel footprint).
float pixel_footprint(float z) { return 2.0 * z * u_tan_half_fov / float(u_size.y); }

bool on_screen(ivec2 q) { return q.x >= 0 && q.y >= 0 && q.x < u_size.x && q.y < u_size.y; }

// max(c, 0)^power, the NLM filters' normal weight (power: the pass's NORMAL_POWER constant):
// four squarings where it is 16 (NORMAL_POWER_16, the default; pow is exp(log) on CPUs).
float normal_weight(float c, float power) {
    c = max(c, 0.0);
#ifdef NORMAL_POWER_16
    c *= c;
    c *= c;
    c *= c;
    return c * c;
#else
    return pow(c, power);
#endif
}

// Radiance as the filters accept it: NaN/Inf samples are dropped (ok = false), negative
// channels are clamped to 0 (a radiance estimate is never negative). Finite as one comparison
// a channel (|v| <= the largest float: false for NaN and +-Inf) where all_finite makes two.
vec3 sanitize(vec3 v, out bool ok) {
    ok = all(lessThanEqual(abs(v), vec3(3.4028234663852886e38)));
    return ok ? max(v, vec3(0.0)) : vec3(0.0);
}

// Scales v down so that its luminance is at most cap (keeps the hue of a clamped firefly).
vec3 clamp_luminance(vec3 v, float cap) {
    float l = luminance(v);
    return l > cap ? v * (cap / l) : v;
}

// The 3x3 interleave: nine rotations of one sample pattern, so that a 3x3 box over the
// result sees all nine (Keller & Heidrich's interleaved sampling). Angle in radians.
float interleave_angle(ivec2 pixel) {
    int k = (pixel.x % 3) + 3 * (pixel.y % 3);
    return 2.0 * PI * (float(k) + 0.5) / 9.0;
}

