"""Certificates: robot classes and proven bounds, domains of validity, controllers.

Submodules are imported on demand; nothing heavy happens at import.
"""
