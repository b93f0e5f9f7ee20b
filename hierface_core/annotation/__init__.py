"""Annotation: the bootstrapped Active Shape Model that places landmarks on a video."""
