"""Spec strings from keyword arguments.

Every environment is named by the same spec string as on the command line (``hanoi:7``,
``stacking:5:random``) and built by the Rust crate's parser, so a layout or goal the crate learns
works here unchanged, and a bad one fails with the parser's own message (a ``ValueError``).
"""

from __future__ import annotations

import operator


def spec_string(family: str, size: int, option: str | None = None, size_name: str = "size") -> str:
    """``family:size`` with ``:option`` (a layout or a goal) when given; None means the default.
    ``size_name`` is the keyword that gave ``size`` (``discs``, ...), for messages.

    >>> spec_string("stacking", 5, "random")
    'stacking:5:random'
    """
    if isinstance(size, bool):  # an int to Python, but never meant as a number of discs
        raise TypeError(f"{family}: {size_name} must be an integer, got {size!r}")
    try:
        size = operator.index(size)
    except TypeError:
        raise TypeError(f"{family}: {size_name} must be an integer, got {size!r}") from None
    if size < 0:
        # The parser would read the "-" as a range of variants (0 gets its own message).
        raise ValueError(f"{family}: {size_name} must be at least 1, got {size}")
    if option is None:
        return f"{family}:{size}"
    if not isinstance(option, str) or not option or any(c in option for c in ":,"):
        raise ValueError(f"{option!r} is not a layout or goal name for {family}")
    return f"{family}:{size}:{option}"


def hanoi(discs: int, goal: str | None = None) -> str:
    """The Hanoi variant with ``discs`` discs; ``goal`` as the crate names it (None: default)."""
    return spec_string("hanoi", discs, goal, "discs")


def stacking(plates: int, layout: str | None = None) -> str:
    """The Stacking variant with ``plates`` plates placed by ``layout`` (None: the default)."""
    return spec_string("stacking", plates, layout, "plates")


def hiking(stars: int, layout: str | None = None) -> str:
    """The Hiking variant with ``stars`` stars placed by ``layout`` (None: the default)."""
    return spec_string("hiking", stars, layout, "stars")
