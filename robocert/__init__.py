"""robocert: certified dynamics, bounds, trajectories and controllers for robots.

The Python API in four calls (:mod:`robocert.api`)::

    import robocert

    robot = robocert.load_robot("examples/robots/rpdr.toml")
    cert = robocert.certify(robot, domain=robocert.DomainSpec(...))
    plan = robocert.plan(robot, path, certificate=cert)
    sim = robocert.simulate(robot, controller, plan, certificate=cert)

Subpackages, lowest layer first: the ground modules (:mod:`robocert.errors`,
:mod:`robocert.fields`, :mod:`robocert.tasks`, :mod:`robocert.io`,
:mod:`robocert.provenance`, :mod:`robocert.progress`), :mod:`robocert.dynamics`,
:mod:`robocert.certifier`, :mod:`robocert.planner`, :mod:`robocert.report`,
and on top :mod:`robocert.pipeline` with the command line (:mod:`robocert.cli`).
Importing ``robocert`` imports none of them: each name below is loaded on
first use.
"""

from __future__ import annotations

import importlib
from typing import Any

__version__ = "0.1.0"

#: Public name -> the module that defines it.
_LAZY = {
    "load_robot": "robocert.dynamics",
    "Robot": "robocert.dynamics",
    "certify": "robocert.api",
    "plan": "robocert.api",
    "simulate": "robocert.api",
    "save": "robocert.api",
    "DomainSpec": "robocert.api",
    "BoundOptions": "robocert.api",
    "RobocertError": "robocert.errors",
}

__all__ = ["__version__", *_LAZY]


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'robocert' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(__all__)
