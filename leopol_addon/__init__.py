"""leopol core: polarimetric microfacet optics, orbits and imaging, free of ``bpy``.

Everything in this package imports with numpy alone (plus ``sgp4``/``OpenEXR`` where the
module says so), so it can be tested and benchmarked outside Blender. Inside this package
use relative imports only: the same code runs as the top-level ``leopol_addon`` package
(tests, CLI) and as a sub-package of the Blender add-on.
"""

__version__ = "0.1.0"
