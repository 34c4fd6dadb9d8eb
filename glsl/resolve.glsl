// The reconstruction's last stage, after compose: antialiasing, so that a pixel shows what
// covers its area (a box filter, what a many-spp jittered reference and other renderers
// show) rather than the one surface its centre sees. Oracle: mgl_gi/oracle/resolve.py.
// The denoisers filter each surface on its own (their histories follow the surface a pixel's
// sample hit, and the demodulated radiance is remodulated with that sample's albedo), so only
// the colour, after compose, can be mixed across a silhouette. Two variants:
//
// COVERAGE (without the frame jitter): geometric antialiasing. Four primary rays through the
// pixel's rotated-grid subsample points (RGSS) find which surfaces cover its area; a subsample
// on the pixel's own surface (its object) takes the pixel's colour, one on another surface
// takes the colour of the nearest of the 8 neighbours whose sample is on that surface (none:
// the pixel's own); the pixel is their mean. Shading stays one sample per pixel, as with MSAA;
// where no silhouette crosses the pixel it is unchanged.
//
// TEMPORAL (the frame jitter, mgl_gi/jitter.py): temporal antialiasing (Karis 2014; Salvi
// 2016's variance clipping; the survey of Yang, Liu & Salvi 2020), which accumulates the
// jittered samples into the box-filtered image, under motion only where the pixel's 3 x 3
// holds another object than its own (a silhouette may cross it). Elsewhere the pixel is this
// frame's colour: the denoiser's history already averages the jittered samples over the
// pixel's area (rnlm_temporal), and resampling the resolved colour every frame blurred shading
// edges and let silhouettes leak (measured below). Where the 3 x 3 is mixed:
//   - this frame's colour is COVERAGE's (its four subsample rays), so a pixel without a history
//     (the first frame, a cut, a disocclusion) is antialiased at once;
//   - the neighbours that count are those whose sample is on an object covering the pixel (its
//     own, or one a subsample ray hit): a pixel wholly on one side of a silhouette neither
//     takes the other side's history (the depth range below) nor keeps it (the clip box), one
//     the silhouette crosses keeps both. Before, the whole 3 x 3 counted: at a bright object's
//     silhouette against a dark floor the box spanned both, the floor pixels next to it took
//     its colour through the resampling and kept it, and the error grew along the path
//     (tools/sweep.py's paper_room path, 160x90, rnlm+jitter relMSE per frame 0.0086 at frame
//     1 -> 0.0152 at frame 13, mean 0.01169; now 0.0082 -> 0.0065, mean 0.00736; moving_object
//     0.01296 -> 0.00880);
//   - the previous resolved colour at the pixel centre minus the motion (the surface's, as
//     the prepass measured it at the sample), from the texels whose sample lay within the
//     depth range of the counted neighbours (where those points were last frame, widened by
//     u_depth_tol, relative; the sky as the farthest depth): Catmull-Rom over the 4 x 4
//     texels where the 2 x 2 nearest all did, else bilinear over those of the 2 x 2 that
//     did, renormalised; none: no history. Colour clipping alone does not stop a
//     disocclusion (a silhouette's neighbourhood holds both colours, so the occluder's
//     would trail behind it: measured), and a test against the pixel's own sample would
//     reject the silhouettes the jitter alternates between their sides (measured: no
//     antialiasing there);
//   - the history is clipped towards the counted neighbours' mean, to the box
//     mean +- gamma sigma in YCoCg (variance clipping);
//   - blend: c = mix(history, this frame, alpha), alpha = max(1 / u_frames, u_alpha) (under
//     motion each side also weighted by 1 / (1 + its displayed luminance), Karis 2014) with
//     u_frames the frames since the history restarted (1: no history).
//   "Mixed" is by object id only, as COVERAGE's: an object's own depth edges (a mesh in front
//   of itself) get no temporal antialiasing under motion.
//   STATIC (nothing moves), every pixel: no resampling, no tests and no clipping (the lighting
//   is static), alpha at least u_alpha_static, so the image keeps following the denoiser's
//   progressive estimate while a silhouette averages its sides.
//   The history (taa_history, half floats): the colour and this frame's view depth
//   (SKY_DEPTH on the sky).
// Writes the resolved colour (`color`) and its tone-mapped `display`.
#include "lib/screen.glsl"
#include "lib/intersect.glsl"
#include "lib/gbuffer.glsl"
#include "lib/tonemap.glsl"
#include "lib/outputs.glsl"

#ifndef TONEMAP
#define TONEMAP TONEMAP_CLAMP
#endif

uniform sampler2D u_composed;
uniform float u_exposure;        // stops (display)

OUTPUT(rgba32f, color)
OUTPUT(rgba8, display)

// The 8 neighbours around the pixel clockwise from the top left (x right, y down): (-1,-1)
// (0,-1) (1,-1) (1,0) (1,1) (0,1) (-1,1) (-1,0). The rotated-grid subsample points are a
// quarter turn (x, y) -> (-y, x) apart, from (-0.125, -0.375); a quarter turn moves a
// neighbour two places along the ring, so the neighbours of subsample s by distance from it
// are those of subsample 0 (NEAR0, the oracle sorts them) turned s times: the ring's
// positions P of NEAR0 in the ring turned by s (constant indices; no array indexed by lane).
const ivec2 NEAR0[8] = ivec2[8](ivec2(0, -1), ivec2(-1, 0), ivec2(-1, -1), ivec2(1, 0), ivec2(1, -1), ivec2(0, 1),
                                ivec2(-1, 1), ivec2(1, 1));
const int NEAR0_RING[8] = int[8](1, 7, 0, 3, 2, 5, 6, 4);
const ivec2 RING[8] = ivec2[8](ivec2(-1, -1), ivec2(0, -1), ivec2(1, -1), ivec2(1, 0), ivec2(1, 1), ivec2(0, 1),
                               ivec2(-1, 1), ivec2(-1, 0));

// The objects of the pixel's 3 x 3 samples: the centre's and the ring's (clockwise from the top
// left, clamped to the edge as fetches are), by four textureGathers instead of nine fetches;
// returns whether the ring holds another object than the centre (a silhouette may cross the
// pixel).
bool ring_objects(ivec2 pixel, out float id0, out float ring[8]) {
    vec2 inv = 1.0 / vec2(u_size);
    // a gather at texel corner (x, y) returns (x-1, y), (x, y), (x, y-1), (x-1, y-1)
    vec4 g00 = textureGather(u_object_id, vec2(pixel) * inv);
    vec4 g10 = textureGather(u_object_id, vec2(pixel + ivec2(1, 0)) * inv);
    vec4 g01 = textureGather(u_object_id, vec2(pixel + ivec2(0, 1)) * inv);
    vec4 g11 = textureGather(u_object_id, vec2(pixel + ivec2(1, 1)) * inv);
    id0 = g00.y;
    ring = float[8](g00.w, g00.z, g10.z, g10.y, g11.y, g01.y, g01.x, g00.x);
    bool mixed = false;
    for (int i = 0; i < 8; ++i) mixed = mixed || abs(ring[i] - id0) > 0.5;
    return mixed;
}

// The coverage-weighted colour (COVERAGE's, module header): four rays through the pixel's
// rotated-grid subsample points; a subsample on the pixel's own object takes the pixel's
// colour, one on another object the colour of the nearest of the 8 neighbours whose sample is
// on that object (none: the pixel's own); the pixel is their mean. Where all 8 neighbours'
// samples are on the pixel's object (`mixed` false) none can, and the pixel is its own colour
// whatever the subsamples hit: the rays are a loop of 4 iterations where mixed and none
// elsewhere, since llvmpipe runs both sides of a branch but leaves a loop once no lane is in it
// (its body still runs once with no lane active: one ray's cost for every pixel, not four;
// measured 0.53x the pass's CPU time at 1280x720 on paper_room, tools/bench_frame.py).
// `covered`: bit k set where ring neighbour k's object is one a subsample hit (TEMPORAL's
// counted neighbours; a mask, not the subsamples' ids in an array a lane indexes).
vec3 coverage_colour(ivec2 pixel, vec3 current, bool mixed, float id0, float ring[8], out uint covered) {
    vec3 sum = vec3(0.0);
    float ring0[8] = ring;                          // unturned, for the mask
    vec2 o = vec2(-0.125, -0.375);                  // subsample s's offset from the centre
    ivec2 rx = ivec2(1, 0), ry = ivec2(0, 1);       // s quarter turns, as columns
    covered = 0u;
    int n = mixed ? 4 : 0;
    for (int s = 0; s < n; ++s) {
        float id = float(trace_scene(u_cam_pos, camera_ray(vec2(pixel) + 0.5 + o), INF, false).object);
        bool taken = abs(id - id0) <= 0.5;          // the pixel's own object: its own colour
        ivec2 off = ivec2(0);
        for (int k = 0; k < 8; ++k) {               // else the nearest neighbour on that object (none: its own)
            bool take = !taken && abs(ring[NEAR0_RING[k]] - id) <= 0.5;
            off = take ? NEAR0[k] : off;
            taken = taken || take;
#ifdef TEMPORAL
            covered |= abs(ring0[k] - id) <= 0.5 ? (1u << uint(k)) : 0u;
#endif
        }
        sum += texelFetch(u_composed, clamp(pixel + off.x * rx + off.y * ry, ivec2(0), u_size - 1), 0).rgb;
        o = vec2(-o.y, o.x);
        rx = ivec2(-rx.y, rx.x);
        ry = ivec2(-ry.y, ry.x);
        ring = float[8](ring[2], ring[3], ring[4], ring[5], ring[6], ring[7], ring[0], ring[1]);
    }
    return mixed ? 0.25 * sum : current;
}

#ifdef TEMPORAL
uniform sampler2D u_taa_history_prev;
uniform float u_frames;          // frames since the history restarted, this one included (1: none)
uniform float u_alpha;           // least weight of this frame under motion
uniform float u_alpha_static;    // ... in a static scene
uniform float u_gamma;           // variance clipping: the box is mean +- gamma sigma
uniform float u_depth_tol;       // widening of the counted neighbours' depth range a history texel must lie in
OUTPUT(rgba16f, taa_history)

const float SKY_DEPTH = 65504.0;   // the sky's view depth in the history (the largest half float)

vec3 rgb_to_ycocg(vec3 c) {
    return vec3(0.25 * c.r + 0.5 * c.g + 0.25 * c.b, 0.5 * c.r - 0.5 * c.b, -0.25 * c.r + 0.5 * c.g - 0.25 * c.b);
}
vec3 ycocg_to_rgb(vec3 c) { return vec3(c.x + c.y - c.z, c.x + c.z, c.x - c.y - c.z); }

// Catmull-Rom weights of the 4 texels around a point at fraction t past the second one.
vec4 catmull_rom(float t) {
    float t2 = t * t, t3 = t2 * t;
    return vec4(-0.5 * t3 + t2 - 0.5 * t, 1.5 * t3 - 2.5 * t2 + 1.0, -1.5 * t3 + 2.0 * t2 + 0.5 * t, 0.5 * t3 - 0.5 * t2);
}

// The history at a point of last frame's image (pixels), from the texels whose sample lay in
// the depth range `z_range` (module header); `found`: any of the 2 x 2 nearest did.
vec3 history_at(vec2 P, vec2 z_range, out bool found) {
    vec2 c = P - 0.5;
    ivec2 base = ivec2(floor(c));
    vec2 t = c - vec2(base);
    vec4 wx = catmull_rom(t.x), wy = catmull_rom(t.y);
    vec3 cubic = vec3(0.0), linear = vec3(0.0);
    float w_linear = 0.0, matched = 0.0;
    for (int j = 0; j < 4; ++j)
        for (int i = 0; i < 4; ++i) {
            ivec2 q = clamp(base + ivec2(i - 1, j - 1), ivec2(0), u_size - 1);
            vec4 h = texelFetch(u_taa_history_prev, q, 0);
            cubic += wx[i] * wy[j] * h.rgb;
            if (i >= 1 && i <= 2 && j >= 1 && j <= 2) {
                float m = (h.a >= z_range.x && h.a <= z_range.y) ? 1.0 : 0.0;
                float b = (i == 2 ? t.x : 1.0 - t.x) * (j == 2 ? t.y : 1.0 - t.y) * m;
                linear += b * h.rgb;
                w_linear += b;
                matched += m;
            }
        }
    found = w_linear > 1e-4;
    return max(matched == 4.0 ? cubic : linear / max(w_linear, 1e-20), vec3(0.0));
}

// The history clipped towards the box's centre onto the box (Karis 2014's clip, in YCoCg).
vec3 clip_to_box(vec3 history, vec3 mean, vec3 extent) {
    vec3 d = history - mean;
    vec3 r = abs(d) / max(extent, vec3(1e-7));
    float m = max(r.x, max(r.y, r.z));
    return m > 1.0 ? mean + d / m : history;
}

vec3 temporal_resolve(ivec2 pixel, vec3 current, vec4 pos) {
#ifdef STATIC
    vec3 history = texelFetch(u_taa_history_prev, pixel, 0).rgb;
    bool found = u_frames > 1.0;
    float alpha_min = u_alpha_static;
#else
    // The objects covering the pixel (its sample's; where the 3 x 3 is mixed, also those its
    // subsample rays hit) and this frame's colour, COVERAGE's; then the counted neighbours'
    // (those on a covering object) mean and standard deviation of colour in YCoCg and the range
    // of their view depths where those points were last frame (moved back by their objects'
    // velocity, seen from last frame's camera). Module header.
    float id0, ring[8];
    bool mixed = ring_objects(pixel, id0, ring);
    uint covered;
    current = coverage_colour(pixel, current, mixed, id0, ring, covered);
    vec3 m1 = vec3(0.0), m2 = vec3(0.0);
    float count = 0.0;
    vec2 z_range = vec2(INF, 0.0);
    for (int k = 0; k < 9; ++k) {
        ivec2 q = pixel + (k < 8 ? RING[k] : ivec2(0));
        float id = k < 8 ? ring[k] : id0;
        bool covering = abs(id - id0) <= 0.5 || (k < 8 && ((covered >> uint(k)) & 1u) != 0u);
        if (!on_screen(q) || !covering) continue;
        vec3 y = rgb_to_ycocg(texelFetch(u_composed, q, 0).rgb);
        m1 += y;
        m2 += y * y;
        count += 1.0;
        vec4 pq = gbuffer_position4(q);
        float z = SKY_DEPTH;
        if (pq.w > 0.0) {
            vec3 before = pq.xyz - object_velocity(int(id + 0.5));
            z = dot(before - u_prev_cam_pos, u_prev_cam_forward);
        }
        z_range = vec2(min(z_range.x, z), max(z_range.y, z));
    }
    m1 /= count;
    vec3 sigma = sqrt(max(m2 / count - m1 * m1, vec3(0.0)));
    z_range *= vec2(1.0 - u_depth_tol, 1.0 + u_depth_tol);
    vec2 P = vec2(pixel) + 0.5 - gbuffer_motion(pixel);
    bool matches;
    vec3 history = history_at(P, z_range, matches);
    bool found = u_frames > 1.0 && matches && all(greaterThanEqual(P, vec2(0.0))) && all(lessThan(P, vec2(u_size)));
    float alpha_min = mixed ? u_alpha : 1.0;      // away from silhouettes: this frame's colour
    history = max(ycocg_to_rgb(clip_to_box(rgb_to_ycocg(history), m1, u_gamma * sigma)), vec3(0.0));
#endif
    float alpha = found && all_finite(history) ? max(1.0 / u_frames, alpha_min) : 1.0;
#ifdef STATIC
    vec3 resolved = mix(history, current, alpha);
#else
    // Under motion each side weighs 1 / (1 + its displayed luminance) besides its alpha (Karis
    // 2014): a history far brighter than this frame's sample (an emitter's radiance left behind
    // its trailing edge, which the clip box spans where the emitter covers part of the pixel)
    // fades in a few frames instead of as (1 - alpha)^k. A still scene keeps the plain mean
    // (the weights would bias its convergence to the box-filtered image).
    float expose = exp2(u_exposure);
    float w_history = (1.0 - alpha) / (1.0 + expose * luminance(history));
    float w_current = alpha / (1.0 + expose * luminance(current));
    vec3 resolved = (w_history * history + w_current * current) / (w_history + w_current);
#endif
    float depth = pos.w > 0.0 ? view_depth(pos.xyz) : SKY_DEPTH;
    STORE(taa_history, pixel, half_round(vec4(resolved, depth)));
    return resolved;
}
#endif


void shade(ivec2 pixel) {
    vec3 current = texelFetch(u_composed, pixel, 0).rgb;
    vec3 resolved = current;
#ifdef TEMPORAL
    resolved = temporal_resolve(pixel, current, gbuffer_position4(pixel));
#endif
#ifdef COVERAGE
    float id0, ring[8];
    bool mixed = ring_objects(pixel, id0, ring);
    uint covered;                                   // (TEMPORAL's)
    resolved = coverage_colour(pixel, current, mixed, id0, ring, covered);
#endif
    STORE(color, pixel, vec4(resolved, 1.0));
    STORE(display, pixel, display_value(resolved, u_exposure, TONEMAP));
}

#include "lib/entry.glsl"
