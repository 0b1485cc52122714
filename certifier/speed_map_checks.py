r"""Checks against a certificate's speed map (Lemma 5.2K / Theorem 5.2K).

A domain certificate may carry a ``speed_map`` block (:mod:`robocert.certifier.speed_map`):
cells K of the actuated box of D', each with its own c1(K), c2(K) and the radii r'(K),
r(K), m(K) and restart block computed from them. A consumer of the file

* recomputes those radii from each cell's c1(K), c2(K), zeta1 and e and checks that
  c1(K) and c2(K) are capped and consistent as :mod:`~robocert.certifier.speed_map`
  requires (:func:`recheck_speed_map`, called by
  :func:`robocert.certifier.verification_setup.recheck_domain_certificate`);
* checks a reference against the local bound ||qdot_d|| <= L(q'_d) / T_i, with the D'
  margin of each sample compared with the local radius and the loop's m with the map's
  m_max (:func:`map_reference_checks`, for
  :func:`robocert.certifier.verification_setup.reference_checks`).

Numbers read from JSON are compared with their recomputation by :func:`same_number`,
exactly (JSON keeps floats to the last bit; null stands for inf): the radii are lower
bounds and m an exact count (:mod:`robocert.certifier.realtime_radii`), so a stated value
even one ulp above its recomputation would no longer be one. :data:`RECHECK_RTOL` is the
slack of the comparisons of a bound with its attained value. Units: rad (m for
prismatic coordinates), s, rad/s.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from robocert.certifier.exact_compare import (
    at_most_sum,
    box_distance_lower,
    margin_upper,
    product_at_most,
    quotient_down,
    sum_at_most,
    worst_speed,
)
from robocert.certifier.realtime_radii import iterations, radii, restart_radii
from robocert.certifier.speed_map_result import SpeedMap
from robocert.certifier.verification_result import Check
from robocert.dynamics.references import Reference, SampledReference
from robocert.errors import CertificateError, StageFileError
from robocert.provenance import StageDoc

__all__ = ["certificate_speed_map", "recheck_speed_map", "cell_in_box", "c2_box_holds",
           "map_reference_checks", "same_number", "same_restart", "RECHECK_RTOL",
           "REFERENCE_IN_DOMAIN",
           "REFERENCE_SPEED", "SPEED_MAP_ITERATIONS"]

#: name of the check that the flown reference's q' stays in D' (kind ``guarantee``)
REFERENCE_IN_DOMAIN = "reference in D' (Theorem 5.1)"
#: name of the check of eq. 5.23 on the flown reference's speed (kind ``guarantee``)
REFERENCE_SPEED = "reference speed (eq. 5.23)"
#: name of the check that the loop's m is the speed map's m_max at least (kind ``guarantee``)
SPEED_MAP_ITERATIONS = "iterations m >= m_max of the speed map (Theorem 5.2K)"


def certificate_speed_map(cert: Mapping[str, Any] | None,
                          path: str | Path = "certificate.json") -> SpeedMap | None:
    """The ``speed_map`` block of a domain certificate dict as a :class:`SpeedMap`, or None
    without one.

    Raises:
        StageFileError: the block is malformed (names the file and the field).
    """
    block = None if cert is None else cert.get("speed_map")
    if block is None:
        return None
    if not isinstance(block, dict):
        raise StageFileError(path, "", "speed_map",
                             f"expected an object, got {type(block).__name__}")
    try:
        return SpeedMap.from_dict(block)
    except CertificateError as exc:
        raise StageFileError(path, "", "", str(exc).replace("domain certificate: ", "")
                             ) from None


#: Relative slack of a bound against its attained value (c1 >= c1 attained, c2(K) <= the
#: global c2, ...), where both come from separate computations.
RECHECK_RTOL = 1e-9


def same_number(stated: Any, want: float | int | bool) -> bool:
    """Whether a number read from JSON (None: inf) is the recomputed ``want``, exactly."""
    if isinstance(want, bool) or isinstance(stated, bool):
        return stated is want
    if stated is None:
        return isinstance(want, float) and math.isinf(want)
    if not isinstance(stated, int | float) or isinstance(stated, bool):
        return False
    if isinstance(want, float) and not math.isfinite(want):
        return False
    return float(stated) == float(want)


def same_restart(stated: Mapping[str, Any], want: Mapping[str, Any]) -> str | None:
    """The first key of the recomputed restart block ``want`` that ``stated`` contradicts."""
    for key, val in want.items():
        if key != "reason" and (key not in stated or not same_number(stated[key], val)):
            return key
    return None


def recheck_speed_map(doc: StageDoc, glob: dict[str, Any], zeta1: float, e: float,
                       lower: np.ndarray, upper: np.ndarray, c2_lower: np.ndarray,
                       c2_upper: np.ndarray) -> None:
    """Recompute the ``speed_map`` block of a domain certificate (Lemma 5.2K of
    :mod:`robocert.certifier.speed_map`) and refuse a file stating other values.

    The map's copy of the global numbers must be the certificate's (recomputed above).
    For every cell: inside the actuated box of D'; a cell not proven has no radius of its own
    (r = r' = 0, no m, no valid restart); a proven cell has c1(K) >= its attained value
    and, the global c1 being proven, c1(K) <= c1 (M_K lies in the manifold part of D');
    c2(K) >= its attained value, and <= the global c2 when its box lies in the global
    c2's box; its passive range P_K (``passive``, else P) lies in P; its box of c2
    contains K x P_K grown by ``growth`` (it is that box, or for an ``inherited`` cell
    the box of the larger cell it comes from), with r'(K) <= growth - e; and
    r'(K), r(K) (eqs. 5.16, 5.19), m(K) (eq. 5.24) and the restart block
    (:func:`restart_radii` with the growth and the map's T_i) are recomputed from c1(K),
    c2(K), zeta1 and e. A proven cell without c1 (the enclosure of phi excludes 0 on
    it) states r = r' = inf, m = 1; that claim, like c1 itself, rests on the digest.
    The cells together must cover the actuated box of D' (checked exactly from their
    faces): the proof of Theorem 5.2K needs a cell holding every start.
    """
    sm = doc.section("speed_map")
    for key, want in (("zeta1", zeta1), ("e", e), ("Ti", glob["Ti"])):
        if not same_number(sm.lookup(key), want):
            raise sm.fail(key, f"states {sm.lookup(key)!r}, the certificate {want!r}; the "
                               "file was edited; certify again")
    n = sm.integer("n", minimum=1)
    if n > lower.size:
        raise sm.fail("n", f"{n} exceeds the {lower.size} coordinates of D'")
    if not (np.array_equal(sm.vector("domain.lower", lower.size), lower)
            and np.array_equal(sm.vector("domain.upper", lower.size), upper)):
        raise sm.fail("domain", "is not the certificate's box D'; certify again")
    gw = sm.section("global")
    for key in ("r", "m", "c1", "c2", "proven"):
        if not same_number(gw.lookup(key), glob[key]):
            raise gw.fail(key, f"states {gw.lookup(key)!r}, the certificate gives "
                               f"{glob[key]!r}; the file was edited; certify again")
    bad = same_restart(gw.section("restart"), glob["restart"])
    if bad is not None:
        raise gw.fail(f"restart.{bad}", "is not the certificate's restart block; the file "
                                        "was edited; certify again")
    cells = sm.lookup("cells")
    if not isinstance(cells, list) or not cells:
        raise sm.fail("cells", "expected a non-empty list of cells")
    g_c1, g_c2 = glob["c1"], glob["c2"]
    boxes = []
    for i, raw in enumerate(cells):
        if not isinstance(raw, dict):
            raise sm.fail(f"cells[{i}]", "expected an object")
        cell = StageDoc(raw, doc.path, f"speed_map.cells[{i}]")
        _recheck_cell(cell, n, zeta1, e, glob, lower, upper, c2_lower, c2_upper, g_c1, g_c2)
        boxes.append((cell.vector("lower", n), cell.vector("upper", n)))
    covered = _covered(np.array([b[0] for b in boxes]), np.array([b[1] for b in boxes]),
                       lower[:n], upper[:n])
    if covered is None:
        raise sm.fail("cells", f"cut the actuated box of D' into more than "
                               f"{COVER_CHECK_MAX} pieces, too many to check that they "
                               "cover it; certify with fewer cells")
    if not covered:
        raise sm.fail("cells", "do not cover the actuated box of D' (Theorem 5.2K needs a "
                               "cell holding every start); certify again")


def _passive(cell: StageDoc, n: int, lower: np.ndarray, upper: np.ndarray
             ) -> tuple[np.ndarray, np.ndarray]:
    """P_K of a cell (its ``passive`` box, else P), refused unless inside P. That it holds
    the manifold over the cell rests, like c1, on the digest."""
    if not cell.has("passive"):
        return lower[n:], upper[n:]
    p_lo = cell.vector("passive.lower", lower.size - n)
    p_hi = cell.vector("passive.upper", lower.size - n)
    if not (np.all(p_lo <= p_hi) and np.all(p_lo >= lower[n:]) and np.all(p_hi <= upper[n:])):
        raise cell.fail("passive", "is not a box inside the passive range of D'; certify "
                                   "again")
    return p_lo, p_hi


#: Most elementary boxes of the check that the cells cover the actuated box of D'.
COVER_CHECK_MAX = 4_000_000


def _covered(lo: np.ndarray, hi: np.ndarray, a_lo: np.ndarray, a_hi: np.ndarray
             ) -> bool | None:
    """Whether the boxes [lo_k, hi_k] (rows) cover the box [a_lo, a_hi] exactly (None:
    more than :data:`COVER_CHECK_MAX` elementary boxes to check).

    The faces of the boxes and of A cut A into elementary boxes, each inside or outside
    every given box (no face crosses one); A is covered when every elementary box lies in
    some given box. Exact in floating point: only comparisons of the stated numbers."""
    cuts = [np.unique(np.clip(np.concatenate([lo[:, k], hi[:, k], [a_lo[k], a_hi[k]]]),
                              a_lo[k], a_hi[k])) for k in range(a_lo.size)]
    shape = tuple(len(c) - 1 for c in cuts)
    if math.prod(shape) > COVER_CHECK_MAX:
        return None
    hit = np.zeros(shape, dtype=bool)
    for b_lo, b_hi in zip(lo, hi, strict=True):
        idx = tuple(slice(int(np.searchsorted(c, max(b_lo[k], a_lo[k]))),
                          int(np.searchsorted(c, min(b_hi[k], a_hi[k]))))
                    for k, c in enumerate(cuts))
        hit[idx] = True
    return bool(hit.all())


def cell_in_box(lo: np.ndarray, hi: np.ndarray, lower: np.ndarray,
                upper: np.ndarray) -> bool:
    """Whether [lo, hi] is a box (lo < hi) inside [lower, upper], exactly (no slack: the
    map's cells are cut from the box by linspace and midpoints, which stay inside it)."""
    return bool(np.all(lo < hi) and np.all(lo >= lower) and np.all(hi <= upper))


def c2_box_holds(c2_lo: np.ndarray, c2_hi: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                 growth: float) -> bool:
    """Whether the box [c2_lo, c2_hi] contains [lo, hi] grown by ``growth`` on every side
    (rad / m), decided exactly: c2_lo <= lo - growth and hi + growth <= c2_hi as real
    numbers (the builder rounds the grown box outward, so it passes)."""
    return bool(np.all(at_most_sum(c2_lo, lo, -float(growth)))
                and np.all(sum_at_most(hi, float(growth), c2_hi)))


def _recheck_cell(cell: StageDoc, n: int, zeta1: float, e: float, glob: dict[str, Any],
                  lower: np.ndarray, upper: np.ndarray, c2_lower: np.ndarray,
                  c2_upper: np.ndarray, g_c1: float, g_c2: float) -> None:
    """One cell of :func:`recheck_speed_map`."""
    lo, hi = cell.vector("lower", n), cell.vector("upper", n)
    if not cell_in_box(lo, hi, lower[:n], upper[:n]):
        raise cell.fail("lower", "the cell is not a box inside the actuated box of D'")
    proven = cell.boolean("proven")
    restart = cell.section("restart")
    m_stated = cell.lookup("m")

    def expect(key: str, want: Any, why: str) -> None:
        if not same_number(cell.lookup(key), want):
            raise cell.fail(key, f"states {cell.lookup(key)!r}, but {why} give {want!r}; "
                                 "the file was edited; certify again")

    if not proven:
        expect("r", 0.0, "a cell not proven (no radius of its own)")
        expect("r_prime", 0.0, "a cell not proven (no radius of its own)")
        if m_stated is not None or restart.lookup("valid", False) is not False:
            raise cell.fail("restart.valid", "a cell not proven has no m and no valid "
                                             "restart block; certify again")
        return
    c1, c2 = cell.optional_number("c1"), cell.optional_number("c2")
    if c1 is None:
        expect("r", math.inf, "a cell holding no point of the manifold")
        expect("r_prime", math.inf, "a cell holding no point of the manifold")
        if m_stated != 1 or not (restart.lookup("valid", False) is True
                                 and restart.lookup("r", 0.0) is None
                                 and restart.lookup("m", None) == 1):
            raise cell.fail("m", "a cell holding no point of the manifold has m = 1 and "
                                 "the restart block {valid: true, r: inf, m: 1}; certify "
                                 "again")
        return
    if c2 is None:
        raise cell.fail("c2", "a proven cell needs a proven c2; certify again")
    for key, val in (("c1", c1), ("c2", c2)):
        att = cell.number(f"{key}_attained", nonnegative=True)
        if not val > 0.0 or val < att * (1.0 - RECHECK_RTOL):
            raise cell.fail(key, f"{val!r} is not an upper bound of the attained {att!r}; "
                                 "certify again")
    if glob["proven"] and c1 > g_c1 * (1.0 + RECHECK_RTOL):
        raise cell.fail("c1", f"{c1!r} exceeds the global c1 = {g_c1!r}, which bounds the "
                              "manifold in the cell too (speed_map.py caps c1(K) by it); "
                              "certify again")
    growth = cell.number("growth", positive=True)
    p_lo, p_hi = _passive(cell, n, lower, upper)
    c2_lo = cell.vector("c2_box.lower", lower.size)
    c2_hi = cell.vector("c2_box.upper", lower.size)
    if not c2_box_holds(c2_lo, c2_hi, np.concatenate([lo, p_lo]), np.concatenate([hi, p_hi]),
                        growth):
        raise cell.fail("c2_box", "does not contain the cell x P_K grown by its growth; "
                                  "certify again")
    inside = bool(np.all(c2_lo >= c2_lower) and np.all(c2_hi <= c2_upper))
    if inside and glob["proven"] and c2 > g_c2 * (1.0 + RECHECK_RTOL):
        raise cell.fail("c2", f"{c2!r} exceeds the global c2 = {g_c2!r} over a box inside "
                              "the global c2's box; certify again")
    r_prime, _, r = radii(c1, c2, zeta1)
    if not sum_at_most(r_prime, e, growth):          # r' <= growth - e, exactly
        raise cell.fail("growth", f"r' = {r_prime!r} exceeds growth - e = {growth - e!r}, so "
                                  "the ball of Lemma 5.2K leaves the box of c2; certify again")
    m, _ = iterations(c1, r, zeta1, e)
    expect("r_prime", r_prime, "c1(K), c2(K) and zeta1 (eq. 5.16)")
    expect("r", r, "c1(K), c2(K) and zeta1 (eq. 5.19)")
    expect("m", m, "c1(K), r(K), zeta1 and e (eq. 5.24)")
    want = restart_radii(c1, c2, zeta1, e, growth, None, glob["Ti"])
    bad = same_restart(restart, want)
    if bad is not None:
        raise restart.fail(bad, f"states {restart.lookup(bad, 'missing')!r}, but restarts "
                                f"from the previous iterate (c1(K), c2(K), zeta1, e) give "
                                f"{want[bad]!r}; the file was edited; certify again")


def _moves(reference: Reference, tk: np.ndarray, ts: float, t_end: float
           ) -> tuple[np.ndarray, np.ndarray]:
    """(speeds, rate): ||qdot_d(t_k)|| and the chord speeds, and the rate whose product
    with ts is the most q_d moves in [t_k, t_k + ts] (rad/s), per sample (for a sampled
    reference the largest slope of its linear interpolation there, at least the speed
    and the chord)."""
    qd, dqd, _ = reference.at(tk)
    speeds = np.linalg.norm(dqd, axis=1)
    if not isinstance(reference, SampledReference):
        return speeds, speeds
    qk = reference.at(np.append(tk, tk[-1] + ts))[0]
    chords = np.linalg.norm(np.diff(qk, axis=0), axis=1) / ts
    seg = np.linalg.norm(np.diff(reference.q, axis=0), axis=1) / np.diff(reference.t)
    first = np.clip(np.searchsorted(reference.t, tk, side="right") - 1, 0, seg.size - 1)
    last = np.clip(np.searchsorted(reference.t, np.minimum(tk + ts, t_end), side="left") - 1,
                   0, seg.size - 1)
    slope = np.array([float(np.max(seg[a:max(a, b) + 1])) for a, b in zip(first, last,
                                                                          strict=True)])
    return np.maximum(speeds, chords), np.maximum(np.maximum(speeds, chords), slope)


def map_reference_checks(robot: Any, reference: Reference, tk: np.ndarray, ts: float,
                          t_end: float, cert: Mapping[str, Any], smap: SpeedMap,
                          restarts: bool, T_i: float, m: int | None) -> dict[str, Check]:
    """:func:`reference_checks` against a certificate's speed map (its docstring)."""
    qf = reference.q_full_at(robot, tk)
    bound = smap.local_bounds(qf, restarts)
    ends = np.minimum(bound, np.append(bound[1:], bound[-1]))
    speeds, rate = _moves(reference, tk, ts, t_end)
    k, ok_speed = worst_speed(speeds, ends, T_i)
    radii_text = "r*(K)" if restarts else "r(K)"
    checks = {REFERENCE_SPEED: Check(
        float(speeds[k]), ok_speed, limit=float(quotient_down(ends[k], T_i)),
        kind="guarantee",
        condition=(f"||qdot_d|| of the reference flown, at the simulator's samples (1 / f_s "
                   f"= {ts:g} s), <= L(q'_d) / T_i of the certificate's speed map ({radii_text}"
                   ", Theorem 5.2K), decided exactly; value and limit (rounded down) at "
                   + ("the sample of the largest ratio" if ok_speed else
                      "the first sample that exceeds it")
                   + f", t = {float(tk[k]):.6g} s" + ("" if ok_speed else ": exceeded")))}
    c1, zeta1, e = float(cert["c1"]["value"]), float(cert["zeta1"]), float(cert["e"])
    lower = np.asarray(cert["domain"]["lower"], float)
    upper = np.asarray(cert["domain"]["upper"], float)
    d = rate * ts
    margin = margin_upper(c1, rate, ts, zeta1, e)      # outward: the comparison is sound
    worst = box_distance_lower(qf, lower, upper)
    far = ~np.asarray(product_at_most(rate, ts, bound))     # d_k <= L(q'_d(t_k)), exactly
    j = int(np.argmax(far)) if far.any() else int(np.argmin(worst - margin))
    ok_box = bool(not far.any() and np.all(worst >= margin))
    text = ("at every sample t_k the margin c1 d_k / (1 - zeta1) + e (rad; d_k the "
            "reference's largest move in the next sample period, at most L(q'_d(t_k)); "
            "Lemma 5.1 with the cell's or the global constants) <= the distance of "
            "q'_d(t_k) to the boundary of D' (Theorem 5.1); value and limit at the "
            f"tightest sample, t = {float(tk[j]):.6g} s")
    if not ok_box:
        text += (f"; d_k = {float(d[j]):.4g} exceeds L = {float(bound[j]):.4g}" if far.any()
                 else f"; q'_d = {np.round(qf[j], 6).tolist()} is {float(worst[j]):.4g} "
                      "from the box's boundary")
    checks[REFERENCE_IN_DOMAIN] = Check(float(margin[j]), ok_box, limit=float(worst[j]),
                                        kind="guarantee", condition=text)
    if m is not None:
        m_max = smap.m_max(restarts)
        ok_m = m_max is not None and int(m) >= m_max
        checks[SPEED_MAP_ITERATIONS] = Check(
            int(m), bool(ok_m), limit=m_max, kind="guarantee",
            condition=("the loop's iterations per initiation m >= m_max, the largest m over "
                       f"the cells of the speed map ({'m*(K)' if restarts else 'm(K)'}), so "
                       "every cell's own m is reached (Theorem 5.2K)"))
    return checks
