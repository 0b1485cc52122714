"""Presentation: report text from templates, figures, the seeds' printed numbers.

This layer reads the result objects of :mod:`robocert.certifier` and
:mod:`robocert.planner` and never computes a bound; matplotlib and Jinja2 are
imported only when a figure or a report is made.
"""
