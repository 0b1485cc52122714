"""What a controller's certified condition concludes, and the rules shared by the laws.

* :class:`Guarantee` - the outcome of a condition (``holds`` True / False / None, the
  numbers compared, a note, and whether the bounds it uses are proven), the ``guarantee``
  block of simulation.json; :func:`enforce` refuses a failed condition unless overridden.
* :class:`Unmodelled` and :func:`without_exact_model` - a simulated loop with terms the
  law does not model (friction, a torque limit, sensor effects) is not certified by an
  exact-model condition; the note, starting with :data:`NOT_EXACT_MODEL`, names them.
* :func:`map_condition` - eqs. 5.23-5.24 against a certified speed map (Theorem 5.2K).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from robocert.certifier.exact_compare import product_at_most, quotient_down
from robocert.certifier.verification_map import MapSpeedAlong
from robocert.errors import CertificateError, ControllerGainError

__all__ = ["Guarantee", "enforce", "Unmodelled", "NOT_EXACT_MODEL", "without_exact_model",
           "map_condition"]


@dataclass
class Guarantee:
    """Outcome of a controller's certified condition.

    Attributes:
        condition: the condition in words and maths.
        holds: True / False, or None when the controller has no certified condition,
            the numbers it needs are unavailable, or the condition does not apply to the
            simulated loop (a plant term the law does not model; the note names it).
        values: the numbers compared.
        note: what the condition buys, or why it was not checked.
        proven: False when the bounds the condition uses are not proven (then ``holds``
            is never True: a passed comparison with unproven numbers certifies nothing).
    """

    condition: str
    holds: bool | None
    values: dict[str, Any] = field(default_factory=dict)
    note: str = ""
    proven: bool = True

    def to_dict(self) -> dict[str, Any]:
        """The guarantee as a dict (the ``guarantee`` block of simulation.json)."""
        return {"condition": self.condition, "holds": self.holds, "values": self.values,
                "note": self.note, "proven": self.proven}

    @classmethod
    def from_dict(cls, data: Any, where: str = "guarantee") -> Guarantee:
        """Rebuild a guarantee from :meth:`to_dict`.

        Raises:
            CertificateError: a key is missing or has the wrong type (names the field).
        """
        if not isinstance(data, dict):
            raise CertificateError(f"{where}: expected a table, got {type(data).__name__}")
        for key, types, what in (("condition", str, "a string"),
                                 ("holds", (bool, type(None)), "true, false or null"),
                                 ("values", dict, "a table"), ("note", str, "a string"),
                                 ("proven", bool, "true or false")):
            if key not in data:
                raise CertificateError(f"{where}: missing field '{key}'")
            if not isinstance(data[key], types):
                raise CertificateError(f"{where}: field '{key}' must be {what}, got "
                                       f"{data[key]!r}")
        return cls(data["condition"], data["holds"], dict(data["values"]), data["note"],
                   data["proven"])


def enforce(guarantee: Guarantee, override: bool = False) -> Guarantee:
    """Raise when the condition fails and there is no override; returns the guarantee.

    Raises:
        ControllerGainError: ``guarantee.holds`` is False and ``override`` is False.
    """
    if guarantee.holds is False and not override:
        raise ControllerGainError(guarantee.condition, guarantee.values,
                                  f"gains violate {guarantee.condition}: "
                                  + ", ".join(f"{k}={v}" for k, v in guarantee.values.items())
                                  + " (refused; set override = true to run outside the "
                                    "guarantee)")
    return guarantee


@dataclass(frozen=True)
class Unmodelled:
    """What a simulated loop has beyond a law's model D(q), C(q, qdot), g(q): friction, a
    torque limit, sensor effects (built by
    :func:`robocert.certifier.verification_setup.unmodelled_terms`).

    Attributes:
        terms: each term in words, naming the joints and the numbers with their units.
        values: the numbers by name (added to the guarantee's ``values``).
    """

    terms: tuple[str, ...] = ()
    values: dict[str, Any] = field(default_factory=dict)


#: How the note of a guarantee starts when its exact-model condition does not apply.
NOT_EXACT_MODEL = "not certified: the exact-model condition does not apply"


def without_exact_model(guarantee: Guarantee, unmodelled: Unmodelled | None,
                        compared: str) -> Guarantee:
    """``guarantee`` when the loop is the law's model (``unmodelled`` None or empty); else
    not certified (``holds`` None, or False when the comparison fails, which no plant
    term rescues), the note naming the terms the law leaves out and saying how the
    comparison (``compared``) came out, for information."""
    if unmodelled is None or not unmodelled.terms:
        return guarantee
    found = {True: "holds", False: "fails", None: "certifies nothing"}[guarantee.holds]
    note = (f"{NOT_EXACT_MODEL}: the simulated loop has {'; '.join(unmodelled.terms)}, which "
            "the law does not model, so the error does not obey e'' + Kd e' + Kp e = 0. "
            f"{compared} {found}, for information")
    return Guarantee(guarantee.condition, False if guarantee.holds is False else None,
                     {**guarantee.values, **unmodelled.values}, note, guarantee.proven)


def map_condition(along: MapSpeedAlong, T_i: float, m: int, values: dict[str, Any]) -> bool:
    """Eqs. 5.23-5.24 against a speed map (Theorem 5.2K): the tightest piece's speed <= its
    radius / T_i and m >= the largest m(K) of the cells holding the reference; the numbers
    go into ``values`` (rad/s, and the cell's index). The speed is compared exactly
    (speed T_i <= radius, :func:`~robocert.certifier.exact_compare.product_at_most`, no
    slack); the limit recorded is the largest float at most radius / T_i."""
    limit = quotient_down(along.radius, T_i)
    values.update({"m_required": along.m_required, "qdot_peak": along.peak,
                   "qdot_tightest": along.speed, "qdot_limit_tightest": limit,
                   "cell_tightest": along.cell})
    ok_m = along.m_required is not None and m >= along.m_required
    return bool(ok_m and product_at_most(along.speed, T_i, along.radius))
