"""The embedded synthetic sample speaker: a drawn talking face whose landmarks are exact.

``hierface demo`` trains on it on a machine with no data, and tests use it as exact
ground truth. The face is synthetic and says so: every frame carries the caption
:data:`~hierface_core.sample.face.CAPTION` in its bottom-left corner.

Modules: :mod:`.espeak` (speech and phoneme timings from eSpeak NG),
:mod:`.face` (the 82-point face model and its renderer), :mod:`.speaker`
(articulation from phonemes, and the corpus files).
"""
