"""Synthesis and rendering (paper section 6): cluster choice and appearance prediction per
frame (eqs 8-11), smoothing, parent-approximation, colour and the output video.
"""
