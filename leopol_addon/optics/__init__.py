"""Polarimetric optics: the Priest–Meier microfacet pBRDF (``pbrdf``) assembled from one
definition of each term — Fresnel amplitudes and the facet Mueller matrix (``fresnel``), slope
distribution, Smith masking and facet geometry (``microfacet``), beam bases and Stokes rotations
(``mueller``), the float64 error function (``special``) — plus Stokes helpers (``stokes``), the
material library (``materials``) and the paper's analyses (Figs. 2–5)."""
