"""
The `risley` subcommands that need ROS: launch, record, experiment, calibrate, score, view.

Applications on top of the nodes: each starts or listens to a node graph.  Each is one
module listed in the entry-point group `risley.commands`, as the ROS-free subcommands of
risley_core are (`risley_core.apps.cli` says what such a module provides).
"""
