"""kinlab: Kinect + MOCAP human-motion dataset lab.

This package is only the thin console dispatcher (``kinlab``); the work lives in
the room packages ``labsim``, ``capture``, ``calibration``, ``postproc`` and
``tracker`` (see docs/ARCHITECTURE.md). No room imports this package.
"""

__version__ = "0.1.0"
