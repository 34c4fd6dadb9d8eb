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

// The plane distance of a neighbour tap in pixel footprints, in one multiply-add a tap (the
// spatial filters' taps: rnlm_spatial, rnlm_young). A tap's point is the camera plus its view
// depth times its film point's ray scaled to unit depth (lib/camera.glsl camera_plane_ray), and
// that ray is linear in the pixel, so for a tap at offset o (steps of `step` pixels) with the
// stored view depth z_q (in u_depth_unit) n.(p_q - p) / (plane_sigma fp) =
// z_q (ray_n + o.x step_n.x + o.y step_n.y) - depth_n, the depth unit, the step and
// 1 / (plane_sigma fp) folded into the constants. (A normalised ray per tap cost more than the
// rest of the tap's arithmetic.)
struct TapPlane {
    float ray_n;     // n . the centre's film ray, scaled
    vec2 step_n;     // n . the ray's change per step in x and y, scaled
    float depth_n;   // n . (p - camera), scaled
};

// The constants for the pixel at p (its normal n): plane_sigma footprints at p's depth.
TapPlane tap_plane(ivec2 pixel, vec3 p, vec3 n, int step, float plane_sigma) {
    float inv_plane = 1.0 / (plane_sigma * pixel_footprint(view_depth(p)));
    float aspect = float(u_size.x) / float(u_size.y);
    float ray_scale = u_depth_unit * inv_plane;
    TapPlane t;
    t.ray_n = dot(n, camera_plane_ray(film_point(pixel))) * ray_scale;
    t.step_n = vec2(dot(n, u_cam_right) * 2.0 * u_tan_half_fov * aspect / float(u_size.x),
                    -dot(n, u_cam_up) * 2.0 * u_tan_half_fov / float(u_size.y)) * (float(step) * ray_scale);
    t.depth_n = dot(n, p - u_cam_pos) * inv_plane;
    return t;
}

// The signed plane distance of the tap at offset o (steps) whose stored view depth is z_q.
float tap_plane_distance(TapPlane t, float z_q, ivec2 o) {
    return z_q * (t.ray_n + float(o.x) * t.step_n.x + float(o.y) * t.step_n.y) - t.depth_n;
}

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

