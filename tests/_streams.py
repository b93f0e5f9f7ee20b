"""Pushing a stream one frame at a time, as the live microphone does."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np


def one_frame(pipe, row):
    """Push one frame's features into a FramePipeline; the frame that comes out (its params and clusters), or
    None while it waits for its look-ahead."""
    r = pipe.push(np.asarray(row, dtype=np.float64).reshape(1, -1))
    if r.n_frames == 0:
        return None
    return SimpleNamespace(params={k: v[0] for k, v in r.params.items()},
                           clusters={k: int(v[0]) for k, v in r.clusters.items()})
