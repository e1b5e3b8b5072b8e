"""Orbit geometry (bpy-free): TLE parsing and SGP4 propagation, time scales, TEME/ECEF/ENU
frames, the Sun and Earth's shadow, attitude modes and pass geometry.

The Blender layer and the light-curve renderer call :func:`.passes.pass_geometry` (one call per
pass: arrays over the epochs, with ``k_s``/``k_v`` in the body frame); see :mod:`.passes`.
Modules import ``sgp4`` and numpy only.
"""
