"""The workflows that tie the stages together, one layer above them (docs/adr/0009).

Training a model from a project, training with the detail layer (which renders each training frame, so it
needs :mod:`~hierface_core.synthesis`), and training into a model folder: what ``hierface train``, the
cross-validation, the demo and the GUI's Train run.
"""
