"""OpenGL plumbing: the headless context, the GLSL preprocessor, compute dispatch and timers."""
