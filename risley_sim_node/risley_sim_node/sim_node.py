"""Entry point of the risley sim node.

Skeleton: the node itself is the subject of the node-graph issue (#3).  It exists so
that the package builds and `ros2 run risley_sim_node sim_node` resolves.
"""

import sys


def main(argv=None) -> int:
    print("risley_sim_node: not implemented yet (see issue #3)", file=sys.stderr)
    return 1


if __name__ == "__main__":
    sys.exit(main())
