"""
Images: rendering the target plane through the prisms (`render`) and detecting the
marker in a frame (`detect`).

May import `risley_core.optics`.
"""
