"""Entry point of the risley tracker node.

Skeleton: the node itself is the subject of the node-graph issue (#3).  It exists so
that the package builds and `ros2 run risley_tracker_node tracker_node` resolves.
"""

import sys


def main(argv=None) -> int:
    print("risley_tracker_node: not implemented yet (see issue #3)", file=sys.stderr)
    return 1


if __name__ == "__main__":
    sys.exit(main())
