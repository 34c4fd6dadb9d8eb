"""Shared maths of the NumPy oracles (float64, vectorized over pixels).

rng: the counter-based hash of glsl/lib/rng.glsl; camera: the pinhole; brdf: the
factored BRDF of eq. 3 and its sampling; shapes: ray/shape intersection (closed
form and sphere tracing); world: the scene model turned into flat arrays the other
modules index; lights: next-event estimation and MIS.
"""
