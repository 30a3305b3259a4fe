"""
The `risley` subcommands that need ROS: each starts or listens to a node graph.

launch, record, experiment, calibrate, score, view and soak: applications on top of the
nodes.  Each is one module listed in the entry-point group `risley.commands`, as the ROS-free
subcommands of risley_core are (`risley_core.apps.cli` says what such a module provides).
"""
