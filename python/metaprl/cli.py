"""The ``metaprl`` command, compiled into the package: the Rust CLI itself, run in this process.

``pip install ./python`` installs it as the ``metaprl`` entry point (and ``python -m metaprl``),
so the sweep driver and the tests need no separate binary on PATH. ``METAPRL_BIN`` names another
``metaprl`` executable to use instead (a ``cargo build --release`` one, say).
"""

from __future__ import annotations

import os
import signal
import sys

# What the CLI handles itself: the first one saves a checkpoint and exits 128 + its number.
_CLI_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


def main(args: list[str] | None = None) -> int:
    """Run ``metaprl ARGS`` (``sys.argv[1:]`` by default) and return its exit status. Meant as a
    program's main: the CLI owns the process's signals while it runs, and a usage error or
    ``--help`` exits the process from inside (status 2 or 0), as the binary does."""
    from metaprl import _native

    # Python's own SIGINT handler would be chained behind the CLI's and raise KeyboardInterrupt
    # once it returns: hand these signals to the CLI exactly as the binary gets them.
    for sig in _CLI_SIGNALS:
        if signal.getsignal(sig) not in (signal.SIG_DFL, signal.SIG_IGN):
            signal.signal(sig, signal.SIG_DFL)
    return _native.main(["metaprl", *(sys.argv[1:] if args is None else args)])


def command() -> list[str]:
    """How to run the CLI from another process: ``METAPRL_BIN`` if set, else this package's
    ``python -m metaprl`` with the current interpreter (no PATH needed)."""
    binary = os.environ.get("METAPRL_BIN")
    return [binary] if binary else [sys.executable, "-m", "metaprl"]
