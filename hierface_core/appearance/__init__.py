"""Shape and appearance models (paper section 4.1): Procrustes alignment, PCA, the point
distribution model, shape-free luminance by piecewise-affine warp, the combined appearance
model of each node (eqs 1-3), the hierarchy of nodes (section 4) and YIQ colour (section 3).
"""
