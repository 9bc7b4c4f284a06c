"""Claim modules, one per area; each registers its claims with :func:`certificates.register`.

Every module here whose name does not start with ``_`` is imported by the registry.
"""
