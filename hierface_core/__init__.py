"""hierface core: speech-driven facial animation with a hierarchical model.

Pure numpy / scipy / scikit-learn / OpenCV. This package never imports Qt
(see ``tests/core/test_no_qt.py``).
"""

__version__ = "0.1.0"
