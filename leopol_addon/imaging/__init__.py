"""Polarization imaging: detector/camera model (paper Eqs. 13–14), ray generation, ray casting
behind a small interface, fidelity selection, per-face or per-sample Stokes shading, and the
Stokes image with its derived products."""
