// A stage's outputs, declared once for both entry points (mgl_gi/gl/dispatch.py):
//
//     OUTPUT(rgba32f, position)                 // the buffer `position`, image format rgba32f
//     ...
//     STORE(position, pixel, vec4(p, 1.0));     // in shade(): this pixel's value
//
// On the compute entry an OUTPUT is `layout(fmt, binding = k) uniform writeonly image2D
// img_<name>` (k, IMG_UNIT_<name>, defined by mgl_gi/gl/dispatch.py with_image_units: the
// declaration's unit, as moderngl cannot set a uimage2D uniform's) and STORE an imageStore. On the fragment entry it is a colour attachment of the draw's
// framebuffer (`out vec4 out_<name>`, its location given by the dispatcher in declaration
// order; at most GL_MAX_DRAW_BUFFERS = 8 active ones) and STORE an assignment: on llvmpipe
// about 7x cheaper than an imageStore for 8 rgba32f outputs (tools/probe_writes.py).
// The format is the buffer's storage on both entries (the dispatch checks it against the
// pool). Rules for an OUTPUT: each is stored exactly once on every path through shade(),
// at `pixel` only, and never read back in the same dispatch; what must scatter, read back
// (accumulate) or be written on some paths only stays an image2D with imageStore.
// OUTPUT_UINT(rgba32ui, name): the same for an unsigned integer buffer (a uvec4 value).
#ifdef ENTRY_FRAGMENT
#define OUTPUT(FMT, NAME) out vec4 out_##NAME;
#define OUTPUT_UINT(FMT, NAME) out uvec4 out_##NAME;
#define STORE(NAME, PIXEL, VALUE) out_##NAME = (VALUE)
#else
#define OUTPUT(FMT, NAME) layout(FMT, binding = IMG_UNIT_##NAME) uniform writeonly image2D img_##NAME;
#define OUTPUT_UINT(FMT, NAME) layout(FMT, binding = IMG_UNIT_##NAME) uniform writeonly uimage2D img_##NAME;
#define STORE(NAME, PIXEL, VALUE) imageStore(img_##NAME, PIXEL, VALUE)
#endif
