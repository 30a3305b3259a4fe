"""
Images: rendering the target plane through the prisms and detecting the marker.

Rendering the target plane through the prisms (`render`), over an exposure window whose
stamp convention is `exposure`, detecting the marker in a frame (`detect`) and drawing what
the tracker made of a frame (`annotate`, the debug image).

May import `risley_core.optics`.
"""
