"""Polarimetric optics: Fresnel amplitudes, Jones/Mueller algebra, the Priest–Meier microfacet
pBRDF, Stokes helpers, the material library and the paper's analyses (Figs. 2–5)."""
