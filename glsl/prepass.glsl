// Stage 1, prepass: primary visibility into the G-buffer, one ray through each pixel's film point
// (its centre, or the frame's subpixel jitter: lib/camera.glsl film_point).
// Writes (stored as lib/gbuffer.glsl says): normal (world, facing the camera, and in w the
// view-space z signed by the face hit: + front, - back; 0 where nothing is hit), motion (pixels, current
// minus previous), object_id (-1 where nothing is hit); with meshes also geo_normal (the
// geometric normal facing the camera, for ray offsets, where `normal` holds the smooth
// shading normal) and material_id (a mesh part's material); with textures the textured
// albedo. Depth, position, material and (untextured) albedo are computed from these where read.
// MESH_RASTER: the meshes were rasterized first (prepass_raster.glsl) into a visibility
// buffer of triangle ids; here their hit is resolved and merged by depth with the rays of
// the other shapes (the hybrid). Without it, primary rays trace the meshes' BVH too.
#include "lib/intersect.glsl"
#include "lib/camera.glsl"
#include "lib/gbuffer.glsl"
#include "lib/outputs.glsl"

// The stored G-buffer (lib/gbuffer.glsl says how; position, albedo and material are computed
// from these by its readers).
OUTPUT(rgba32f, normal)       // xyz, w = +-depth (the face's sign)
OUTPUT(rg32f, motion)
OUTPUT(r32f, object_id)
#ifdef HAS_MESH
OUTPUT(rgba16f, geo_normal)
OUTPUT(r32f, material_id)     // the hit's material (a mesh part's, or the object's)
#endif
#ifdef HAS_TEXTURES
OUTPUT(rgba32f, albedo)       // the base colour with its texture
#endif
#ifdef MESH_RASTER
uniform isampler2D u_visibility;   // 1 + the triangle drawn at this pixel; 0: none
#endif

void shade(ivec2 pixel) {
    vec2 film = film_point(pixel);
    vec3 rd = camera_ray(film);
#ifdef MESH_RASTER
    Hit h = no_hit(INF);
    int tri = texelFetch(u_visibility, pixel, 0).r - 1;
    if (tri >= 0) resolve_triangle(tri, u_cam_pos, rd, h);
    trace_objects(u_cam_pos, rd, h, false);     // the other shapes, where nearer than the mesh
#else
    Hit h = trace_scene(u_cam_pos, rd, INF, false);
#endif
    if (h.object < 0) {
        STORE(normal, pixel, vec4(0.0));
        STORE(motion, pixel, vec4(film - project_previous(rd), 0.0, 0.0));  // the sky is at infinity
        STORE(object_id, pixel, vec4(-1.0));
#ifdef HAS_MESH
        STORE(geo_normal, pixel, vec4(0.0));
        STORE(material_id, pixel, vec4(-1.0));
#endif
#ifdef HAS_TEXTURES
        STORE(albedo, pixel, vec4(0.0));
#endif
        return;
    }
    vec3 p = u_cam_pos + h.t * rd;
    bool front = dot(rd, h.normal) < 0.0;
    vec3 n = front ? h.normal : -h.normal;
#ifdef HAS_MESH
    STORE(geo_normal, pixel, vec4(n, front ? 1.0 : -1.0));
    n = facing_shading_normal(h, n, -rd);
    STORE(material_id, pixel, vec4(float(h.material)));
#endif
#ifdef HAS_TEXTURES
    STORE(albedo, pixel, vec4(surface_at(h).albedo, 1.0));
#endif
    vec3 previous = p - object_velocity(h.object);
    float depth = dot(p - u_cam_pos, u_cam_forward);
    STORE(normal, pixel, vec4(n, front ? depth : -depth));
    STORE(motion, pixel, vec4(film - project_previous(previous - u_prev_cam_pos), 0.0, 0.0));
    STORE(object_id, pixel, vec4(float(h.object)));
}

#include "lib/entry.glsl"
