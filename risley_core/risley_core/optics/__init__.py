"""
The optics of the paper, Sec. 2-3: geometry, refraction, traces and inverse solutions.

Frames and geometry (`geometry`), vector Snell refraction (`snell`), the forward trace and
the image-based inverse trace (`trace`), the inverse solutions and reachability (`solve`).

The bottom layer: imports no other part of risley_core (numpy only).
"""
