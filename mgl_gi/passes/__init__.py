"""One GL stage per module. Each module's pass has the same name as its GLSL file and its oracle."""
