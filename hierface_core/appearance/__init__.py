"""Shape and appearance models (paper section 3): Procrustes, PCA, the point distribution
model, shape-free textures by piecewise-affine warp, the combined appearance model of each
node (eqs 1-3), the node hierarchy and its placement geometry, and colour (YIQ).
"""
