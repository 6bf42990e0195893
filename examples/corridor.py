"""The paper's real experiment: the Oxford Corridor sequence, Tables II, III and H.

Runs NORM (linear), LM (separate) and SIMU (joint) on all 55 pairs of the bundled Corridor data
against the calibrated F, prints the tables beside the paper's numbers and, with --plot, writes the
pictures. The same as ``fhgraph corridor``.
"""

from __future__ import annotations

import sys

from fhgraph.cli import main as cli_main


def main(argv=None) -> int:
    return cli_main(["corridor", *(sys.argv[1:] if argv is None else argv)])


if __name__ == "__main__":
    sys.exit(main())
