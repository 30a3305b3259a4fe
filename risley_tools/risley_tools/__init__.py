"""
The `risley` subcommands that need ROS: launch, record, experiment, calibrate, view.

Applications on top of the nodes: each starts or listens to a node graph.  They plug
into the ROS-free `risley` command through the entry-point group `risley.commands`.
"""
