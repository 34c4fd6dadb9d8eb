"""NumPy reimplementations of the GL stages, one module per stage with the stage's name.

They are the test oracles: same inputs, same parameters, same maths, written for
clarity rather than speed. An oracle never imports mgl_gi.gl or mgl_gi.passes.
"""
