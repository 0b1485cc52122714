"""The relative rounding margin of the floating-point proven bounds.

Every bound that follows from a sound argument evaluated in floating point is moved
outwards by this relative amount, so that rounding in the evaluation cannot make it
tighter than the quantity it bounds.
"""

from __future__ import annotations

__all__ = ["REL"]

#: Relative rounding margin added to every floating-point proven bound.
REL = 1e-9
