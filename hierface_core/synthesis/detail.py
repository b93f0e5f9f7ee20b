"""The detail layer: the fine texture a node's PCA leaves out, taken from its nearest training frame.

Beyond the paper (docs/adr/0014). Eq 2 keeps the texture modes that hold
``variance_kept`` of the variance, and the synthesized parameters are a regression's, so the
mouth comes out softer than the person's (mouth sharpness about half the training video's,
``hierface evaluate``). The lost part of every training frame is known: its texture minus eq 2
of its own ``c`` (:func:`~hierface_core.speech_appearance.train.texture_residuals`, stored in
the model as ``node.NAME.detail``). At rendering, each child of the root adds the detail of
the training frame nearest in its appearance space, the frame
:class:`~hierface_core.appearance.colour.NearestSource` already picks for its photometric
normalisation (with hysteresis, so the source does not flicker). The detail is that person's
own teeth, lip lines and skin at a mouth of the same appearance: nothing is sharpened and no
noise is added.

It is added after the merge (parent-approximation projects through the root's texture PCA,
which would remove it again), in the root's render frame, over the region the child covers and
a little beyond, fading to nothing at the region's edge
(:data:`~hierface_core.appearance.detail.FADE_PIXELS`), so it adds no seam. A
change of source cross-fades over a few frames (``alpha``). Only children of the root carry
a detail layer: a deeper node's region is inside its ancestor's, whose layer holds its detail.
"""

from __future__ import annotations

import numpy as np

from hierface_core.appearance.detail import DetailModel
from hierface_core.appearance.warp import ReferenceFrame


class _NodeDetail:
    """One child's detail layer in the render frame.

    Attributes
    ----------
    name : str
    residuals : ndarray, shape (n_train, n_region) float16
    targets : ndarray, shape (m,)
        Render-frame texture-vector indices the detail is added to.
    taps : ndarray, shape (m,)
        The region pixel (column of ``residuals``) each target takes: all of them, in order, when the
        render frame is the root's own; the nearest one when it is a smaller copy (a preview).
    weights : ndarray, shape (m,) float32
        The region's fade.
    """

    def __init__(self, name: str, detail: DetailModel, root_frame: ReferenceFrame, render_frame: ReferenceFrame):
        self.name = name
        self.residuals = detail.residuals
        if render_frame is root_frame:
            targets, taps, weights = detail.pixels, np.arange(len(detail.pixels)), detail.weights
        else:
            w, h = root_frame.size
            index = np.full(h * w, -1, np.int64)
            index[root_frame.pixels[detail.pixels]] = np.arange(len(detail.pixels))
            xy = render_frame.source_coordinates(root_frame.shape)
            x = np.clip(np.rint(xy[:, 0]).astype(np.int64), 0, w - 1)
            y = np.clip(np.rint(xy[:, 1]).astype(np.int64), 0, h - 1)
            at = index[y * w + x]
            targets = np.flatnonzero(at >= 0)
            taps = at[targets]
            weights = detail.weights[taps]
        self.targets = np.asarray(targets, np.int64)
        self.taps = np.asarray(taps, np.int64)
        self.weights = np.asarray(weights, np.float32)

    def values(self, sources: np.ndarray) -> np.ndarray:
        """The detail of training frames ``sources`` ``(T,)`` at the targets: ``(T, m)`` float32."""
        d = self.residuals[np.asarray(sources, np.int64)]
        return d[:, self.taps].astype(np.float32) * self.weights


class DetailLayer:
    """Adds the detail of the nearest training frame of each child of the root to a batch of root textures.

    Parameters
    ----------
    model : HierfaceModel
        Children of the root whose ``detail`` is None are skipped.
    render_frame : ReferenceFrame
        The frame the renderer reconstructs the root's texture in (the root's own, or a smaller copy).
    alpha : float
        Cross-fade when the source changes: the new detail's weight per frame (1: switch at once).

    One layer per stream (it carries the cross-fade from batch to batch), one thread at a time.
    """

    def __init__(self, model, render_frame: ReferenceFrame, *, alpha: float = 1.0):
        if not 0 < alpha <= 1:
            raise ValueError(f"alpha must be in (0, 1], got {alpha!r}")
        self.alpha = float(alpha)
        rf = model.root.appearance.frame
        self.nodes = [_NodeDetail(name, node.detail, rf, render_frame) for name, node in model.nodes.items()
                      if node.detail is not None and node.spec.parent == model.hierarchy.root.name]
        self._state: dict[str, np.ndarray] = {}
    def __bool__(self) -> bool:
        return bool(self.nodes)

    def reset(self) -> None:
        self._state.clear()

    def add(self, grey: np.ndarray, sources: dict) -> None:
        """Add to ``grey`` ``(T, n_render_pixels)`` float32, in place, each child's detail of
        ``sources[name]`` ``(T,)`` (training frames), cross-faded from frame to frame."""
        for nd in self.nodes:
            v = nd.values(sources[nd.name])
            if self.alpha < 1:
                state = self._state.get(nd.name)
                for t in range(len(v)):
                    if state is not None:
                        v[t] = state + self.alpha * (v[t] - state)
                    state = v[t]
                self._state[nd.name] = state.copy() if state is not None else None
            grey[:, nd.targets] += v
