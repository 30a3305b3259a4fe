"""
Images: rendering the target plane through the prisms and detecting the marker.

Rendering the target plane through the prisms (`render`) and detecting the marker in a frame
(`detect`).

May import `risley_core.optics`.
"""
