"""
The optics of the paper, Sec. 2-3: geometry, refraction, traces and inverse solutions.

Frames and geometry (`geometry`), lens distortion (`distortion`), vector Snell refraction
(`snell`), the forward trace and the image-based inverse trace (`trace`), the inverse
solutions (`solve`: the interface; `methods`: the paper's methods on the pair as designed;
`reach`: the annulus, the true region near its edges and the status; `numerics`: the secant,
Newton and the closest-pointing search).

The bottom layer: imports no other part of risley_core (numpy only).
"""
