"""Shared, dependency-light definitions used by every side of dotpaint.

This package imports none of ``autopilot``, ``sim_bridge``, ``mission`` or
``tools``: frame conventions, zenoh key expressions and payload schemas, the
drawing file format and MAVLink identities live here so that each process can
use them without breaking the architecture rules.
"""
