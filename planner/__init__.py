"""Certified time-parameterised trajectories (paths, inverse kinematics, toppra).

:func:`plan` times joint paths under the certified speed bound ||qdot|| <= r / T_i
inside D' and verifies them in continuous time; it returns a :class:`PlanResult`.
Given an :class:`OptimalRequest` (a start and a goal configuration) in place of the
paths, it chooses the path as well (direct collocation solved by IPOPT,
:mod:`robocert.planner.optimal`) under the same bounds, verifies it by the same
checks and returns an :class:`OptimalPlanResult`.
"""

from robocert.planner.optimal_result import OptimalPlanResult, OptimalRequest
from robocert.planner.plan_result import PlanResult
from robocert.planner.planning import plan

__all__ = ["plan", "PlanResult", "OptimalRequest", "OptimalPlanResult"]
