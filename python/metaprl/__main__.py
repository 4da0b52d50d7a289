"""``python -m metaprl ARGS``: the ``metaprl`` command (see :mod:`metaprl.cli`)."""

import sys

from metaprl.cli import main

if __name__ == "__main__":
    sys.exit(main())
