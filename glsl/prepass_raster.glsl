// Stage 1, prepass, rasterized half (the paper's hybrid): every mesh triangle is drawn by
// the hardware rasterizer, depth-tested, into a visibility buffer that holds 1 + the id of
// the triangle seen at each pixel centre (0: none). prepass.glsl (MESH_RASTER) then
// intersects that one triangle with the pixel's ray for exact G-buffer values and merges
// it by depth with the ray-traced shapes. Vertices are pulled from the triangle buffer
// (no vertex arrays): vertex i is corner i % 3 of triangle i / 3.
// Compiled twice, with VERTEX_STAGE and with FRAGMENT_STAGE (mgl_gi/passes/prepass.py).
#include "lib/intersect.glsl"

#ifdef VERTEX_STAGE
uniform vec3 u_cam_pos;
uniform mat4 u_view_proj;    // (world - camera) -> clip; y flipped so that image row 0 is texture row 0
flat out int v_triangle;

void main() {
    int tri = gl_VertexID / 3;
    int corner = gl_VertexID - 3 * tri;
    Triangle t = triangles[tri];
    vec3 p = corner == 0 ? t.v0 : (corner == 1 ? t.v1 : t.v2);
    p += meshes[t.mesh].offset.xyz;
    v_triangle = tri;
    gl_Position = u_view_proj * vec4(p - u_cam_pos, 1.0);   // camera-relative: float32 keeps its precision
}
#endif

#ifdef FRAGMENT_STAGE
flat in int v_triangle;
layout(location = 0) out int out_triangle;

void main() {
    out_triangle = v_triangle + 1;
}
#endif
