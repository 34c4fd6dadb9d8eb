// Pinhole camera. Pixel row 0 is the top of the image; pixel centres at +0.5.
uniform vec3 u_cam_pos;
uniform vec3 u_cam_right;
uniform vec3 u_cam_up;
uniform vec3 u_cam_forward;
uniform float u_tan_half_fov;  // tan(fov_y / 2)

uniform vec3 u_prev_cam_pos;   // the previous frame's camera, for motion vectors
uniform vec3 u_prev_cam_right;
uniform vec3 u_prev_cam_up;
uniform vec3 u_prev_cam_forward;
uniform float u_prev_tan_half_fov;

// The unit of view depths stored in half floats (the scene's extent, constant for a scene):
// a depth / u_depth_unit keeps half precision's 2^-11 relative step at any scene scale, where
// a depth in metres overflows half floats beyond 65504 (a scene modelled in millimetres).
uniform float u_depth_unit;

// The frame's subpixel jitter in pixels (mgl_gi/jitter.py: Halton(2, 3); (0, 0) when off):
// the G-buffer and its 1 spp sample are taken through film_point, not the pixel centre.
uniform vec2 u_jitter;
uniform vec2 u_prev_jitter;    // the previous frame's (to rebuild its rays)

// The point of the image the pixel's primary ray goes through, in pixels.
vec2 film_point(ivec2 pixel) { return vec2(pixel) + 0.5 + u_jitter; }

// The ray through a point of the image given in pixels (x right, y down), scaled to unit
// view depth: a point at view depth z on it is u_cam_pos + z * camera_plane_ray(...).
vec3 camera_plane_ray(vec2 pixel_pos) {
    float aspect = float(u_size.x) / float(u_size.y);
    float sx = (2.0 * pixel_pos.x / float(u_size.x) - 1.0) * u_tan_half_fov * aspect;
    float sy = (1.0 - 2.0 * pixel_pos.y / float(u_size.y)) * u_tan_half_fov;
    return u_cam_forward + sx * u_cam_right + sy * u_cam_up;
}

// Direction through a point of the image given in pixels (x right, y down).
vec3 camera_ray(vec2 pixel_pos) { return normalize(camera_plane_ray(pixel_pos)); }

// The ray through a point of the previous frame's image (pixels), in its camera, scaled to
// unit view depth (camera_plane_ray's twin): linear in the point.
vec3 previous_camera_plane_ray(vec2 pixel_pos) {
    float aspect = float(u_size.x) / float(u_size.y);
    float sx = (2.0 * pixel_pos.x / float(u_size.x) - 1.0) * u_prev_tan_half_fov * aspect;
    float sy = (1.0 - 2.0 * pixel_pos.y / float(u_size.y)) * u_prev_tan_half_fov;
    return u_prev_cam_forward + sx * u_prev_cam_right + sy * u_prev_cam_up;
}

// Where a camera-relative offset `d` lands in the previous frame's image, in pixels.
vec2 project_previous(vec3 d) {
    float aspect = float(u_size.x) / float(u_size.y);
    float z = dot(d, u_prev_cam_forward);
    if (z <= 1e-6) return vec2(-1e6);   // behind the previous camera: far off screen
    float sx = dot(d, u_prev_cam_right) / (z * u_prev_tan_half_fov * aspect);
    float sy = dot(d, u_prev_cam_up) / (z * u_prev_tan_half_fov);
    return vec2((sx + 1.0) * 0.5 * float(u_size.x), (1.0 - sy) * 0.5 * float(u_size.y));
}
