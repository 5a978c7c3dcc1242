"""Flight-controller code.  Sees the vehicle only through :mod:`autopilot.hal`."""
