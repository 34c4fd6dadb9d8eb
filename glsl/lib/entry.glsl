// The one place that turns a stage's `void shade(ivec2 pixel)` into a shader
// entry point: a compute main, or a fragment main over a full-screen triangle.
// Which one is compiled is chosen by mgl_gi/gl/dispatch.py (ENTRY_*).
#ifdef ENTRY_COMPUTE
layout(local_size_x = LOCAL_SIZE, local_size_y = LOCAL_SIZE, local_size_z = 1) in;
void main() {
    ivec2 p = ivec2(gl_GlobalInvocationID.xy);
    if (p.x >= u_size.x || p.y >= u_size.y) return;
    shade(p);
}
#else
void main() {
    shade(ivec2(gl_FragCoord.xy));
}
#endif
