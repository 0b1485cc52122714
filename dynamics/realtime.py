"""Real-time code for closed-chain robots: generated C for sigma(q) and the reduced model.

The solvers are unrolled CasADi SX graphs with a fixed number m of steps, so
the generated C has no loop bound to test, no allocation and (for eq. 5.3) no
linear solve inside the iterations:

* :func:`sigma_iteration_function` - eq. 5.3 of the Gunawardana thesis with
  psi_q'(q'_*)^{-1} formed once at the start point q'_*. Since the inverse is
  [[0, I], [phi_p^{-1}, -phi_p^{-1} phi_a]] (see :mod:`robocert.dynamics.closed`), the
  first step sets the actuated block to q exactly and changes the passive
  block by -phi_p*^{-1} (phi - phi_a* (q'_a - q)); the later steps are
  q'_p <- q'_p - phi_p*^{-1} phi(q, q'_p). Only phi_p* (size n' - n) is inverted,
  once, before the iterations.
* :func:`sigma_newton_function` - m Newton steps (the Jacobian re-formed and
  solved at every step), for comparison.
* :func:`inverse_dynamics_function` - sigma by eq. 5.3 followed by the
  reduced inverse dynamics u = D qdd + C qd + g (eqs. 4.10-4.14).

:class:`RealtimeSolver` compiles such a Function (through
:func:`robocert.dynamics.backend.compile_function`, cached on disk; pure CasADi when no
compiler is present) and calls it through a ``casadi.FunctionBuffer`` bound to
preallocated arrays. :func:`c_loop_benchmark` times the generated C in a
tight C loop (warm-started from the previous solution, as in control); its
harness executable is cached and checked against its record before it runs,
like the libraries (:func:`robocert.dynamics.backend.cached_artefact`).
"""

from __future__ import annotations

import hashlib
import os
import subprocess
import tempfile
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from robocert.dynamics.backend import (
    ArtefactUnavailable,
    FastFunction,
    cache_dir,
    cached_artefact,
    compiler_available,
    warn_once,
)
from robocert.dynamics.closed import ClosedChainRobot
from robocert.errors import ModelError

__all__ = [
    "sigma_iteration_function",
    "sigma_newton_function",
    "inverse_dynamics_function",
    "RealtimeSolver",
    "c_loop_benchmark",
]


def _blocks(robot: ClosedChainRobot, qf: ca.SX) -> tuple[ca.SX, ca.SX]:
    """phi_a, phi_p (constraint Jacobian columns of actuated, passive joints) at qf."""
    x = ca.SX.sym("x", robot.n_full)
    jac = ca.Function("phi_jac", [x], [ca.jacobian(robot.sym.phi(x), x)])(qf)
    return jac[:, :robot.n], jac[:, robot.n:]


def sigma_iteration_function(robot: ClosedChainRobot, m: int = 8,
                             name: str = "sigma_iteration") -> ca.Function:
    """``(q, qf_start) -> (qf, residual)``: m steps of eq. 5.3, matrix fixed at qf_start.

    ``residual`` is ||phi(qf)|| (the actuated block of qf equals q exactly).
    """
    if m < 1:
        raise ModelError(f"the number of iterations m must be >= 1, got {m}")
    n, nf = robot.n, robot.n_full
    q = ca.SX.sym("q", n)
    qs = ca.SX.sym("qf_start", nf)
    phi_a, phi_p = _blocks(robot, qs)
    p_inv = ca.inv(phi_p)
    qp = qs[n:] - p_inv @ (robot.sym.phi(qs) - phi_a @ (qs[:n] - q))
    for _ in range(m - 1):
        qp = qp - p_inv @ robot.sym.phi(ca.vertcat(q, qp))
    qf = ca.vertcat(q, qp)
    res = ca.norm_2(robot.sym.phi(qf))
    return ca.Function(name, [q, qs], [qf, res], ["q", "qf_start"], ["qf", "residual"],
                       {"cse": True})


def sigma_newton_function(robot: ClosedChainRobot, m: int = 8,
                          name: str = "sigma_newton") -> ca.Function:
    """``(q, qf_start) -> (qf, residual)``: m Newton steps on psi(q') = [0; q]."""
    if m < 1:
        raise ModelError(f"the number of iterations m must be >= 1, got {m}")
    n, nf = robot.n, robot.n_full
    q = ca.SX.sym("q", n)
    qs = ca.SX.sym("qf_start", nf)
    phi_a, phi_p = _blocks(robot, qs)
    qp = qs[n:] - ca.solve(phi_p, robot.sym.phi(qs) - phi_a @ (qs[:n] - q))
    for _ in range(m - 1):
        qf = ca.vertcat(q, qp)
        qp = qp - ca.solve(_blocks(robot, qf)[1], robot.sym.phi(qf))
    qf = ca.vertcat(q, qp)
    res = ca.norm_2(robot.sym.phi(qf))
    return ca.Function(name, [q, qs], [qf, res], ["q", "qf_start"], ["qf", "residual"],
                       {"cse": True})


def inverse_dynamics_function(robot: ClosedChainRobot, m: int = 8,
                              name: str = "reduced_inverse_dynamics") -> ca.Function:
    """``(q, qf_start, dq, ddq) -> (qf, residual, tau)``: eq. 5.3 then eqs. 4.10-4.14."""
    n, nf = robot.n, robot.n_full
    q = ca.SX.sym("q", n)
    qs = ca.SX.sym("qf_start", nf)
    dq = ca.SX.sym("dq", n)
    ddq = ca.SX.sym("ddq", n)
    qf, res = sigma_iteration_function(robot, m)(q, qs)
    dqf = robot.sym.rho(qf) @ dq
    tau = robot.sym.inverse_dynamics(qf, dqf, ddq)
    return ca.Function(name, [q, qs, dq, ddq], [qf, res, tau],
                       ["q", "qf_start", "dq", "ddq"], ["qf", "residual", "tau"], {"cse": True})


class RealtimeSolver:
    """A compiled fixed-step solver ``(q, qf_start, *extra) -> (qf, residual, *more)``.

    Args:
        function: a Function from this module (dense inputs and outputs).
        compiled: compile to C (falls back to the CasADi VM without a compiler).
        flags: C compiler flags.

    ``step(q)`` warm-starts from the previous solution (call ``reset`` first)
    and returns a view of the internal output array (valid until the next
    call); ``solve(q, q_start)`` returns copies.
    """

    def __init__(self, function: ca.Function, compiled: bool = True,
                 flags: tuple[str, ...] = ("-O3",)) -> None:
        # Keep the FastFunction alive: it owns the FunctionBuffer the buffers are bound to.
        self._fast = fast = FastFunction(function, compiled=compiled, flags=flags)
        self.symbolic, self.function = function, fast.function
        self.is_compiled = fast.is_compiled
        self._eval = fast.evaluate
        self._in, self._out = fast.inputs, [o.reshape(-1) for o in fast.outputs]
        self._q, self._qs = self._in[0], self._in[1]
        self._qf = self._out[0]

    def reset(self, q_start: Any) -> None:
        """Set the solution the next ``step`` starts from (a q' on the constraints)."""
        self._qf[:] = q_start

    def step(self, q: Any, *extra: Any) -> np.ndarray:
        """Solve from the previous solution; returns the internal qf array (no copy)."""
        self._q[:] = q
        self._qs[:] = self._qf
        for dst, src in zip(self._in[2:], extra, strict=True):
            dst[:] = src
        self._eval()
        return self._qf

    def solve(self, q: Any, q_start: Any, *extra: Any) -> tuple[np.ndarray, ...]:
        """One call from ``q_start``; returns copies of all outputs."""
        self._q[:] = q
        self._qs[:] = q_start
        for dst, src in zip(self._in[2:], extra, strict=True):
            dst[:] = src
        self._eval()
        return tuple(o.copy() for o in self._out)

    @property
    def residual(self) -> float:
        """Residual ||phi(qf)|| of the last call (the second output)."""
        return float(self._out[1][0])

    @property
    def outputs(self) -> list[np.ndarray]:
        """The internal output arrays of the last call (qf, residual, ...), no copies."""
        return self._out


_HARNESS = r"""
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include "@SRC@"

static double now(void) {
  struct timespec ts; clock_gettime(CLOCK_MONOTONIC, &ts);
  return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

int main(int argc, char** argv) {
  long calls = atol(argv[1]); int repeats = atoi(argv[2]);
  casadi_int sz_arg, sz_res, sz_iw, sz_w;
  @NAME@_work(&sz_arg, &sz_res, &sz_iw, &sz_w);
  const casadi_real** arg = malloc(sizeof(casadi_real*) * (sz_arg > 2 ? sz_arg : 2) + 64);
  casadi_real** res = malloc(sizeof(casadi_real*) * (sz_res > 2 ? sz_res : 2) + 64);
  casadi_int* iw = malloc(sizeof(casadi_int) * (sz_iw + 1));
  casadi_real* w = malloc(sizeof(casadi_real) * (sz_w + 1));
  static const double q0[@N@] = {@Q0@};
  static const double dqs[@N@] = {@DQ@};
  double q[@N@], qs[@NF@] = {@QS@}, qf[@NF@], r[1];
  @EXTRA_DECL@
  arg[0] = q; arg[1] = qs; @EXTRA_ARG@
  res[0] = qf; res[1] = r; @EXTRA_RES@
  for (int rep = 0; rep < repeats; ++rep) {
    double t0 = now();
    for (long k = 0; k < calls; ++k) {
      double s = (double)labs((k & 2047) - 1024) - 512.0;  /* triangle: q sweeps back and forth */
      for (int i = 0; i < @N@; ++i) q[i] = q0[i] + s * dqs[i];
      @NAME@(arg, res, iw, w, 0);
      for (int i = 0; i < @NF@; ++i) qs[i] = qf[i];
    }
    double t1 = now();
    printf("%.6e %.3e\n", (t1 - t0) / calls, r[0]);
  }
  return 0;
}
"""


def c_loop_benchmark(function: ca.Function, q0: Any, qf0: Any, dq_per_call: Any,
                     calls: int = 200_000, repeats: int = 7,
                     extra_inputs: tuple[Any, ...] = ()) -> np.ndarray:
    """Seconds per call of the generated C of ``function`` in a tight C loop.

    The loop sweeps q = q0 + s dq_per_call with s a triangle wave between -512
    and 512 (one step of dq_per_call per call), warm-starting each call from
    the previous solution, like a controller tracking a moving q. Needs a C
    compiler.

    Args:
        function: ``(q, qf_start, *extra) -> (qf, residual, *...)`` from this module.
        q0: centre of the sweep (n,).
        qf0: a solution q' at (about) the first q of the sweep.
        dq_per_call: change of q per call (n,), rad.
        calls: calls per timed repeat.
        repeats: number of timed repeats.
        extra_inputs: values of the inputs after the second (constant).

    Returns:
        seconds per call, one entry per repeat.

    Raises:
        ModelError: no C compiler, or the harness failed to build or run.
    """
    cc = compiler_available()
    if cc is None:
        raise ModelError("no C compiler available for the C-loop benchmark")
    name = function.name()
    q0, qf0, dqs = (np.asarray(x, dtype=float).ravel() for x in (q0, qf0, dq_per_call))
    n, nf = q0.size, qf0.size
    fmt = ", ".join
    decl, args, ress = [], [], []
    for i, val in enumerate(extra_inputs):
        vals = np.asarray(val, dtype=float).ravel()
        decl.append(f"static double x{i}[{vals.size}] = {{{fmt(repr(float(v)) for v in vals)}}};")
        args.append(f"arg[{i + 2}] = x{i};")
    for i in range(2, function.n_out()):
        decl.append(f"static double y{i}[{function.nnz_out(i)}];")
        ress.append(f"res[{i}] = y{i};")
    with tempfile.TemporaryDirectory() as tmp:
        gen = ca.CodeGenerator(f"{name}.c", {"with_header": False})
        gen.add(function)
        gen.generate(str(Path(tmp)) + os.sep)
        source = (Path(tmp) / f"{name}.c").read_text()
    harness = (_HARNESS.replace("@SRC@", f"{name}.c").replace("@NAME@", name)
               .replace("@NF@", str(nf)).replace("@N@", str(n))
               .replace("@Q0@", fmt(repr(float(v)) for v in q0))
               .replace("@DQ@", fmt(repr(float(v)) for v in dqs))
               .replace("@QS@", fmt(repr(float(v)) for v in qf0))
               .replace("@EXTRA_DECL@", " ".join(decl)).replace("@EXTRA_ARG@", " ".join(args))
               .replace("@EXTRA_RES@", " ".join(ress)))
    source_sha256 = hashlib.sha256((source + harness + cc).encode()).hexdigest()
    exe_name = f"{name}_{source_sha256[:20]}.bin"

    def build(folder: Path) -> list[str]:
        (folder / f"{name}.c").write_text(source)
        (folder / "main.c").write_text(harness)
        return [cc, "-O3", "main.c", "-o", exe_name, "-lm"]

    with tempfile.TemporaryDirectory() as private:
        try:
            try:
                exe = cached_artefact(cache_dir() / "cloop" / exe_name, source_sha256, build)
            except ArtefactUnavailable as exc:
                if exc.reason != "cache":
                    raise
                warn_once(exc.reason, exc.detail, f"{exc}; the C-loop harness is built uncached")
                exe = cached_artefact(Path(private) / exe_name, source_sha256, build)
        except ArtefactUnavailable as exc:
            raise ModelError(f"C-loop benchmark did not compile: {exc}") from exc
        proc = subprocess.run([str(exe), str(int(calls)), str(int(repeats))],
                              capture_output=True, text=True, check=False)
    if proc.returncode != 0:
        raise ModelError(f"C-loop benchmark failed: {proc.stderr[-500:]}")
    rows = [line.split() for line in proc.stdout.strip().splitlines()]
    residual = max(float(r[1]) for r in rows)
    if not np.isfinite(residual):
        raise ModelError("C-loop benchmark: the solver diverged (non-finite residual)")
    return np.array([float(r[0]) for r in rows])
