"""Annotation (paper section 6): landmarks placed with a bootstrapped Active Shape Model: label a
few frames, let the ASM label the next ones, confirm or correct, repeat.
"""
