"""robocert: certified dynamics, bounds, trajectories and controllers for robots.

The importable packages are :mod:`dynamics`, :mod:`certifier` and
:mod:`planner`; this package holds what they share: the exception tree
(:mod:`robocert.errors`), task files (:mod:`robocert.tasks`), atomic outputs
(:mod:`robocert.io`), progress display and the ``robocert`` command line.
"""

__version__ = "0.1.0"
