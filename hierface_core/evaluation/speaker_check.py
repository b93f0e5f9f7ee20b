"""Whether annotated frames show the model's own speaker: the figures against a clip's mouth are the model's
own (its speaker, unseen speech) or another speaker's (``hierface evaluate --other-speaker``).

From the shapes alone (no pixels): each frame's root-node points, aligned to the model's mean shape by a
similarity, are projected on the root's shape PCA. Another face leaves a residual outside the modes (its
proportions are none of the speaker's) or needs modes far beyond their spread. Measured on the models at hand
(root residual over the mean shape's RMS size, median over frames; the expected residual of the speaker's own
frames is the PCA's discarded variance):

=======================  ========  ======================  =======================  =======
model                    expected  own frames              other faces (5 clips)    limit
=======================  ========  ======================  =======================  =======
the sample speaker       0.0028    0.0069 (0.0066 unseen)  0.038 - 0.099            0.012
cnn2 (the shared clip)   0.0045    0.0050 (training)       0.014 - 0.029            0.0135
=======================  ========  ======================  =======================  =======

and the Mahalanobis distance (RMS of the modes in s.d.) is 0.7-1.1 on the own frames, 1.2-5.5 on the others'
(3.45 for the macron clip under the cnn2 model, whose residual is nearest the limit). A face is another's when
the residual exceeds :data:`RESIDUAL_FACTOR` times the expected one and :data:`RESIDUAL_FLOOR` (landmark noise of
about a pixel on a 100-pixel face), or the modes exceed :data:`MODES_LIMIT_SD`. Measured with
the shared data's landmarks; the other faces are the cnn2, macron and three GRID clips.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hierface_core.appearance.pdm import SimilarityTransform

#: A frame set is another face when its median residual exceeds this many times the expected one.
RESIDUAL_FACTOR = 3.0
#: ... and this fraction of the mean shape's size (a pixel of landmark noise on a 100-pixel face).
RESIDUAL_FLOOR = 0.012
#: ... or when its median RMS shape mode exceeds this many s.d.
MODES_LIMIT_SD = 3.0


@dataclass(frozen=True)
class SpeakerCheck:
    """The shape evidence of whose face a clip's landmarks are.

    Attributes
    ----------
    residual : float
        Median over frames of the residual outside the root's shape modes, over the mean shape's RMS size.
    expected : float
        The residual the speaker's own frames leave (the shape PCA's discarded variance), same units.
    modes_sd : float
        Median over frames of the RMS of the shape modes, in s.d.
    """

    residual: float
    expected: float
    modes_sd: float

    @property
    def same_face(self) -> bool:
        limit = max(RESIDUAL_FACTOR * self.expected, RESIDUAL_FLOOR)
        return self.residual <= limit and self.modes_sd <= MODES_LIMIT_SD


def check_speaker(model, points: np.ndarray) -> SpeakerCheck | None:
    """How well ``points`` ``(n_frames, 82, 2)`` (NaN rows: frames without landmarks) fit the model's root
    shape model; None when no frame has every point."""
    root = model.hierarchy.nodes[0]
    idx = np.asarray(root.points)
    app = model.nodes[root.name].appearance
    pca = app.shape_pca
    mean = np.asarray(app.mean_shape, np.float64)
    size = float(np.sqrt(((mean - mean.mean(axis=0)) ** 2).sum(axis=1).mean()))
    pts = np.asarray(points, np.float64)
    full = np.isfinite(pts).all(axis=(1, 2))
    if not full.any() or size <= 0:
        return None
    residual, modes = [], []
    for p in pts[full]:
        q = p[idx]
        a = SimilarityTransform.from_estimate(q, mean)(q).reshape(1, -1)
        b = pca.project(a)
        r = (a - pca.reconstruct(b)).reshape(-1, 2)
        residual.append(np.sqrt((r ** 2).sum(axis=1).mean()) / size)
        modes.append(np.sqrt(np.mean((b / pca.std) ** 2)))
    discarded = max(float(pca.total_variance - np.sum(pca.variances)), 0.0)
    expected = float(np.sqrt(discarded / len(idx)) / size)
    return SpeakerCheck(float(np.median(residual)), expected, float(np.median(modes)))
