"""The maths: form factors from a point to triangles. analytic.py (exact, no occlusion), raster.py
(the z-buffer), views.py (hemicube, focused, paper and hybrid projections through it)."""
