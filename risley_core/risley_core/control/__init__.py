"""
The tracking law and the stages: tracker, stage motion, target paths and ranging.

The tracker (`tracking`), the command semantics and servo law of the rotation stages
(`motion`), the drive train of a stage: encoder errors and backlash (`drive`), target paths
(`targets`), and the range estimate by triangulation over prism
orientations (`ranging`).

May import `risley_core.optics`; works on detections, not on images.
"""
