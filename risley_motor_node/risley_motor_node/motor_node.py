"""Entry point of the risley motor node.

Skeleton: the node itself is the subject of the node-graph issue (#3).  It exists so
that the package builds and `ros2 run risley_motor_node motor_node` resolves.
"""

import sys


def main(argv=None) -> int:
    print("risley_motor_node: not implemented yet (see issue #3)", file=sys.stderr)
    return 1


if __name__ == "__main__":
    sys.exit(main())
