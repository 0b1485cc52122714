"""The outward rounding step beside ``np.nextafter``, interval operations per second of the
backends considered for robocert.certifier.interval, the two executors of IntervalFunction
on a large function (the RPDR's d^2 tau / ds^2, 2 250 instructions), and branch-and-bound
timings on a synthetic trigonometric polynomial.

Run: ``python benchmarks/interval_ops.py`` (crival and python-flint are optional: they are
measured only when installed).
"""

from __future__ import annotations

import time

import casadi as ca
import numpy as np

from robocert.certifier.globalopt import global_max
from robocert.certifier.interval import IntervalFunction


def _rate(fn, n: int, reps: int) -> float:
    fn()
    t0 = time.perf_counter()
    for _ in range(reps):
        fn()
    return n * reps / (time.perf_counter() - t0)


def backends(n: int) -> None:
    """Print interval ops/s on vectors of n boxes for numpy (robocert.certifier.interval) and
    others."""
    rng = np.random.default_rng(0)
    a = rng.uniform(-3, 3, n)
    b = a + rng.uniform(0, 1, n)
    c = rng.uniform(-3, 3, n)
    d = c + rng.uniform(0, 1, n)
    x, y = ca.SX.sym("x"), ca.SX.sym("y")
    lo, hi = np.stack([a, c], axis=1), np.stack([b, d], axis=1)
    for name, e in (("add", x + y), ("mul", x * y), ("sin", ca.sin(x))):
        g = IntervalFunction(ca.Function(name, [x, y], [e]))
        print(f"numpy  n={n:6d} {name}: {_rate(lambda g=g: g.enclose(lo, hi), n, 200):.3g} /s")
    try:
        import ival
    except ImportError:
        pass
    else:
        xi, yi = ival.Interval(a, b), ival.Interval(c, d)
        for name, fn in (("add", lambda: xi + yi), ("mul", lambda: xi * yi),
                         ("sin", lambda: ival.sin(xi))):
            print(f"crival n={n:6d} {name}: {_rate(fn, n, 200):.3g} /s")
    try:
        import flint
    except ImportError:
        return
    xs = [flint.arb(m, r) for m, r in zip((a + b) / 2, (b - a) / 2, strict=True)]
    ys = [flint.arb(m, r) for m, r in zip((c + d) / 2, (d - c) / 2, strict=True)]
    print(f"flint  n={n:6d} add: "
          f"{_rate(lambda: [p + q for p, q in zip(xs, ys, strict=True)], n, 3):.3g} /s")
    print(f"flint  n={n:6d} sin: {_rate(lambda: [p.sin() for p in xs], n, 3):.3g} /s")


def rounding_steps(repeats: int = 21) -> None:
    """Median time of the rounding step ``_up`` (and ``_dn``) against ``np.nextafter`` on
    the arrays of a box bound (64 boxes x 243 coefficients x 6 entries, the vector
    Bernstein form of the PUMA's block torque) and of one box."""
    from robocert.certifier.interval.rounding import _dn, _up

    rng = np.random.default_rng(0)
    for shape in ((64, 243, 6), (6,)):
        x = rng.standard_normal(shape)
        med = {}
        for name, fn, to in (("_up", _up, None), ("nextafter up", np.nextafter, np.inf),
                             ("_dn", _dn, None), ("nextafter down", np.nextafter, -np.inf)):
            args = (x,) if to is None else (x, to)
            ts = []
            for _ in range(repeats):
                t0 = time.perf_counter()
                fn(*args)
                ts.append(time.perf_counter() - t0)
            med[name] = float(np.median(ts))
        up, dn = med["nextafter up"], med["nextafter down"]
        print(f"rounding {x.size:6d} floats: _up {1e6 * med['_up']:8.1f} us, nextafter "
              f"{1e6 * up:8.1f} us, ratio {med['_up'] / up:.2f}; _dn {1e6 * med['_dn']:8.1f}"
              f" us, nextafter {1e6 * dn:8.1f} us, ratio {med['_dn'] / dn:.2f}")


def executors(repeats: int = 7) -> None:
    """Median time of the level-by-level and the instruction-by-instruction executor."""
    from pathlib import Path

    from robocert.dynamics import load_robot
    from robocert.dynamics.path import path_torque_curvature_function

    robot = load_robot(Path(__file__).resolve().parents[1] / "examples" / "robots"
                       / "rpdr.toml")
    g = IntervalFunction(path_torque_curvature_function(robot))
    rng = np.random.default_rng(0)
    centre = np.concatenate([robot.reference, [0.5, 0.3, 0.1, 0.1, 0.2, -0.1, 1.0, 0.2]])
    for n in (1, 78, 500, 1000, 5000):
        c = centre + rng.uniform(-0.01, 0.01, (n, centre.size))
        lo, hi = c - 1e-4, c + 1e-4
        med = {}
        for name, run in (("levels", g._run_levels), ("program", g._run_program)):
            run(lo, hi)
            ts = []
            for _ in range(repeats):
                t0 = time.perf_counter()
                run(lo, hi)
                ts.append(time.perf_counter() - t0)
            med[name] = float(np.median(ts))
        used = ("levels" if n <= g._LEVELLED_BOXES and n * g._n_rows <= g._LEVELLED_MAX
                else "program")
        print(f"executors n={n:5d}: levels {1e3 * med['levels']:8.2f} ms, program "
              f"{1e3 * med['program']:8.2f} ms, ratio {med['levels'] / med['program']:5.2f}"
              f" (enclose uses {used})")


def synthetic(dim: int, max_time_s: float) -> None:
    """max of sum_{i<j} a_ij sin(x_i + x_j) cos(x_i) over [-pi, pi]^dim."""
    a = np.random.default_rng(0).normal(size=(6, 6))
    x = ca.SX.sym("x", dim)
    e = sum(a[i, j] * ca.sin(x[i] + x[j]) * ca.cos(x[i])
            for i in range(dim) for j in range(i + 1, dim))
    f = ca.Function("synthetic", [x], [e], {"cse": True})
    r = global_max(f, (-np.pi * np.ones(dim), np.pi * np.ones(dim)), max_boxes=10**8,
                   max_time_s=max_time_s, batch_size=1024)
    print(f"dim {dim}: {r.status}, attained {r.attained:.6f}, upper {r.upper:.6f}, "
          f"gap {r.gap:.4f}, {r.boxes_processed} boxes, {r.time_s:.1f} s")


if __name__ == "__main__":
    rounding_steps()
    for n in (256, 10_000):
        backends(n)
    executors()
    for dim in (4, 5, 6):
        synthetic(dim, 120.0)
