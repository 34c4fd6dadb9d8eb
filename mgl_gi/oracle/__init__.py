"""NumPy oracles of the GL stages, one module per stage with the stage's name.

Each is written from the maths (DESIGN.md and the paper), in float64, vectorized
over pixels, from the scene model (never the GPU-packed arrays), and follows the
shaders' sampling protocol so that its frames can be compared with the GL frames
pixel by pixel. An oracle never imports mgl_gi.gl, mgl_gi.passes or mgl_gi.scene.gpu.

    from mgl_gi.oracle.prepass import prepass
    from mgl_gi.oracle.pathtrace import pathtrace
    g = prepass(scene, 64, 36)                    # the G-buffer, named like the buffers
    r = pathtrace(scene, 64, 36, bounces=4, seed=0)

(The stage functions are not re-exported here, so that `mgl_gi.oracle.<stage>`
stays the module.)
"""
