"""Synthesis and rendering (paper sections 4.4 and 5): cluster choice and appearance estimate per
frame (eqs 8-11), smoothing, parent-approximation of the child nodes, colour added back, the video.
"""
