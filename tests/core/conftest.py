"""tests/core: the pure core, one folder per package of hierface_core (tests mirror the package).

This file's folder is put on sys.path by pytest, so test modules in the sub-folders import the shared
helpers as ``from _shared import shared_file``.
"""
