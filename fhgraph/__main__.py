"""``python -m fhgraph ...``: the same command line as the ``fhgraph`` script (:mod:`fhgraph.cli`)."""

import sys

from .cli import main

if __name__ == "__main__":
    sys.exit(main())
