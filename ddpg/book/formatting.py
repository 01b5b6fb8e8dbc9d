"""How the book writes a number it computed."""
from __future__ import annotations


def whole(x: float) -> str:
    """A return in whole units, never "-0": a sparse reward's returns sit just below zero
    (an actor that does almost nothing pays a little action cost), and "-0" next to "0"
    would read as a difference that is not there."""
    return f"{int(round(float(x)))}"


def signed_whole(x: float) -> str:
    """A difference of returns in whole units with its sign ("+452", "-12"), and a plain
    "0" where it rounds to nothing: "+0" or "-0" would claim a direction that is not there."""
    n = int(round(float(x)))
    return f"{n:+d}" if n else "0"
