"""Random serial robots of 3-5 joints as robot-file text (modified DH rows).

Revolute and prismatic joints are mixed (at least one of each), the twist angles alpha are
arbitrary (skew joint axes), every link has a mass, a centre of mass off its axes and a full
inertia tensor about it (principal moments from positive second moments, so they satisfy the
triangle inequalities strictly, rotated by a random rotation), prismatic joints have finite
limits and some links a rotor inertia.  Gravity is along -z of the base, the first joint's
axis.

The same construction serves a hypothesis strategy (:func:`serial_robots`) and a seeded
generator (:func:`robot_from_seed`): both feed :func:`robot_text` with draws of numbers in
ranges and of items from lists.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from hypothesis import strategies as st

__all__ = ["robot_text", "robot_from_seed", "serial_robots", "write_robot"]

#: uniform(a, b) -> a number in [a, b].
Uniform = Callable[[float, float], float]
#: pick(items) -> one of them.
Pick = Callable[[Sequence[Any]], Any]


def _rotation(u: Uniform) -> np.ndarray:
    """A rotation matrix from three angles (rad): Rz(a) Ry(b) Rx(c)."""
    a, b, c = u(-np.pi, np.pi), u(-np.pi / 2, np.pi / 2), u(-np.pi, np.pi)
    rz = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
    ry = np.array([[np.cos(b), 0, np.sin(b)], [0, 1, 0], [-np.sin(b), 0, np.cos(b)]])
    rx = np.array([[1, 0, 0], [0, np.cos(c), -np.sin(c)], [0, np.sin(c), np.cos(c)]])
    return rz @ ry @ rx


def _inertia(u: Uniform, mass: float) -> list[float]:
    """A full inertia tensor about the CoM (kg m^2) as (xx, yy, zz, xy, xz, yz).

    Second moments s_k = mass * l_k^2 with half-extents l_k in [0.03, 0.25] m give the
    principal moments I_x = s_y + s_z (and cyclic), which satisfy the triangle
    inequalities with margin 2 min s_k; the tensor is R diag(I) R^T, rounded to 6
    significant digits (far below that margin, so it stays positive definite)."""
    s = [mass * u(0.03, 0.25) ** 2 for _ in range(3)]
    principal = np.diag([s[1] + s[2], s[0] + s[2], s[0] + s[1]])
    r = _rotation(u)
    t = r @ principal @ r.T
    return [float(f"{v:.6g}") for v in (t[0, 0], t[1, 1], t[2, 2], t[0, 1], t[0, 2], t[1, 2])]


def _num(x: float) -> str:
    return f"{float(x):.6g}"


def robot_text(u: Uniform, pick: Pick, name: str = "random arm") -> str:
    """The text of a robot file of 3-5 joints drawn with ``u`` and ``pick``."""
    n = pick([3, 4, 5])
    types = [pick("RP") for _ in range(n)]
    if "P" not in types:
        types[pick(range(1, n))] = "P"
    if "R" not in types:
        types[0] = "R"
    lines = [f'name = "{name}"', "gravity = [0.0, 0.0, -9.81]   # m/s^2", ""]
    for i, joint in enumerate(types):
        alpha = 0.0 if i == 0 else u(-180.0, 180.0)
        a = 0.0 if i == 0 else u(0.0, 0.4)
        d = u(-0.2, 0.3)
        theta = u(-180.0, 180.0)
        mass = u(0.5, 8.0)
        com = [u(-0.15, 0.15) for _ in range(3)]
        lines += ["[[link]]", f'name = "link {i + 1}"', f'joint = "{joint}"',
                  f"alpha = {_num(alpha)}      # deg", f"a = {_num(a)}      # m",
                  f"d = {_num(d)}      # m", f"theta = {_num(theta)}      # deg",
                  f"mass = {_num(mass)}      # kg",
                  f"com = [{', '.join(_num(c) for c in com)}]      # m",
                  f"inertia = [{', '.join(_num(v) for v in _inertia(u, mass))}]  "
                  "# kg m^2 (xx, yy, zz, xy, xz, yz)"]
        if joint == "P":
            lower = u(-0.4, 0.1)
            lines.append(f"limits = [{_num(lower)}, {_num(lower + u(0.1, 0.5))}]      # m")
        if pick([False, True]):
            lines.append(f"rotor_inertia = {_num(u(0.01, 0.5))}      # kg m^2 (kg)")
        lines.append("")
    return "\n".join(lines)


def robot_from_seed(seed: int, name: str | None = None) -> str:
    """The robot file text drawn by a numpy generator seeded with ``seed``."""
    rng = np.random.default_rng(seed)
    return robot_text(lambda a, b: float(rng.uniform(a, b)),
                      lambda items: items[int(rng.integers(len(items)))],
                      name or f"random arm {seed}")


@st.composite
def serial_robots(draw: Callable[[st.SearchStrategy], Any]) -> str:
    """Hypothesis strategy of robot file texts (:func:`robot_text`)."""
    return robot_text(
        lambda a, b: draw(st.floats(a, b, allow_nan=False, allow_infinity=False)),
        lambda items: draw(st.sampled_from(list(items))))


def write_robot(text: str, folder: Path, stem: str = "robot") -> Path:
    """Write ``text`` to ``folder/stem.toml`` and return the path."""
    path = Path(folder) / f"{stem}.toml"
    path.write_text(text, encoding="utf-8")
    return path
