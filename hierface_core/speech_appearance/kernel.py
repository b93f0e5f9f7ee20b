"""The kernel method: a node's appearance parameters predicted from a window of speech (beyond the paper).

The paper predicts each frame's appearance from that frame's speech alone, through the local
linear model of one cluster (eqs 8-11). Here a node's appearance parameters ``c`` are predicted
from the speech parameters of frames ``t - k .. t + k`` (coarticulation: a mouth shape depends on
the sounds either side) by kernel ridge regression with a Gaussian (RBF) kernel:

    z = (window - mean) / sd * w                   (one s.d. for all, w a Gaussian weight per frame)
    c(z) = c_mean + sum_j a_j exp(-gamma ||z - z_j||^2)     over the training windows z_j

with ``a = (K + alpha I)^-1 (C - c_mean)``. The width ``gamma`` (in units of 1 / the window's
dimension) and the penalty ``alpha`` are chosen, like the paper's k, by the held-out error of
predicting ``c`` on blocked folds of the training frames themselves (no fit to any test clip).
The appearance model, the hierarchy and parent-approximation are unchanged: only how speech
predicts appearance differs (docs/adr/0013). The speech parameters keep the speech PCA's own scale
(not each z-scored) and the frames of the window weigh less the farther they lie from the frame
predicted (``KernelConfig.whiten``, ``taper``; docs/adr/0015).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Mapping

import numpy as np

from hierface_core.checks import check_whole
from hierface_core.errors import ConfigError, TrainingError
from hierface_core.progress import Progress, Work
from hierface_core.settings import check_fields, setting
from hierface_core.speech.context import smooth_frames, stack_context

__all__ = ["GAIN_MODES", "METHODS", "KernelConfig", "KernelModel", "fit_kernel_model", "fit_kernel_models",
           "frame_weights", "rbf_kernel"]

#: How speech predicts appearance: the paper's clusters (eqs 8-11), or the kernel method of this module.
METHODS = ("paper", "kernel")
#: Most context frames either side.
MAX_CONTEXT = 12
#: What a gain restores: the whole spread, or the share speech predicts (:attr:`KernelConfig.gain_mode`).
GAIN_MODES = ("full", "predictable")
#: Largest spread restored by :attr:`KernelConfig.gain`.
MAX_GAIN = 4.0


def _check_grid(name: str, values) -> tuple[float, ...]:
    try:
        grid = tuple(float(v) for v in values)
    except (TypeError, ValueError):
        raise ConfigError(f"{name} must be a list of numbers, got {values!r}") from None
    if not grid or not all(math.isfinite(v) and v > 0 for v in grid):
        raise ConfigError(f"{name} must be positive numbers, got {values!r}")
    return grid


@dataclass(frozen=True)
class KernelConfig:
    """Settings of the kernel method.

    Attributes
    ----------
    context : int
        Speech frames either side of the frame predicted (2: 200 ms windows). Live, the frames
        after ``t + lag`` are not heard yet and the newest one stands in for them.
    gammas : tuple of float
        RBF widths tried, in units of 1 / (window dimension).
    alphas : tuple of float
        Ridge penalties tried.
    folds : int
        Blocked folds of the training frames on which the pair is chosen.
    gain : bool
        Restore the spread a regression loses: each appearance mode's predicted deviation from the mean is
        scaled by the training frames' s.d. over that of their held-out predictions (from the same folds)
        after the model's smoothing window (``fit_kernel_model(smoothing=)``, the spread synthesis outputs;
        at least 1, at most :data:`MAX_GAIN`). A regression predicts the conditional mean, and the window
        averages neighbouring frames, so without it the mouth moves less than the person's.
    gain_mode : {"full", "predictable"}
        With ``gain``: "full" restores each mode's whole spread; "predictable" restores it in proportion to
        how well the held-out predictions follow that mode (their correlation r with the training frames':
        ``1 + (full - 1) r``), so a mode speech hardly predicts (the head's, most of the face's) is not
        amplified; its mouth is then softer (docs/adr/0015).
    whiten : bool
        How the window's speech parameters are scaled before the RBF distance: True z-scores each one (every
        speech PCA mode, however little variance it holds, weighs alike); False divides them all by one s.d.
        (the speech PCA's own distances, where the low-variance modes weigh less).
    taper : float
        The s.d., in frames, of a Gaussian weight on the window's frames in the distance (0: every frame
        weighs alike): the frame predicted counts most, its neighbours less with their distance in time.
    """

    context: int = setting(2, flag="--context", label="Context (frames)", kind="whole", low=0, high=MAX_CONTEXT,
                           unit="frames", stage="Synthesis",
                           help="with --method kernel: speech frames either side of each frame's window")
    gammas: tuple[float, ...] = (0.0625, 0.125, 0.25, 0.5, 1.0)
    alphas: tuple[float, ...] = (0.3, 1.0, 3.0)
    folds: int = 5
    gain: bool = setting(False, flag="--gain", label="Restore the spread", kind="flag", stage="Synthesis",
                         help="with --method kernel: restore each appearance mode's spread, which a regression "
                         "shrinks, from the training frames' own held-out predictions")
    gain_mode: str = setting("full", flag="--gain-mode", label="Spread restored", kind="choice", choices=GAIN_MODES,
                             stage="Synthesis", help="with --gain: restore each mode's whole spread (full), or in "
                             "proportion to how well speech predicts that mode (predictable: the held-out "
                             "correlation), so the head's and the face's unpredictable modes are not amplified")
    whiten: bool = setting(False, flag="--whiten", label="Whiten speech", kind="flag", stage="Synthesis",
                           help="with --method kernel: z-score each speech parameter of the window before the "
                           "kernel's distance, rather than keep the speech PCA's own scale")
    taper: float = setting(1.5, flag="--taper", label="Context taper (frames)", kind="number", low=0.0,
                           high=float(MAX_CONTEXT), unit="frames", stage="Synthesis",
                           help="with --method kernel: s.d. in frames of the Gaussian weight of the window's "
                           "frames in the kernel's distance, 0 = all alike")

    def __post_init__(self) -> None:
        check_fields(self)
        object.__setattr__(self, "gammas", _check_grid("kernel widths", self.gammas))
        object.__setattr__(self, "alphas", _check_grid("kernel penalties", self.alphas))
        check_whole("kernel folds", self.folds, 2, 20)

    def to_dict(self) -> dict:
        return {"context": self.context, "gammas": list(self.gammas), "alphas": list(self.alphas),
                "folds": self.folds, "gain": self.gain, "gain_mode": self.gain_mode, "whiten": self.whiten,
                "taper": self.taper}

    @classmethod
    def from_dict(cls, d: dict) -> "KernelConfig":
        """The settings of :meth:`to_dict` (a model's are migrated to them as it is read:
        :data:`~hierface_core.files.model_file.MIGRATIONS`)."""
        if not isinstance(d, dict):
            raise ConfigError(f"kernel settings must be a JSON object, got {type(d).__name__}")
        unknown = set(d) - {f.name for f in dataclasses.fields(cls)}
        if unknown:
            raise ConfigError(f"unknown kernel settings: {', '.join(sorted(unknown))}")
        return cls(**d)


def frame_weights(context: int, taper: float) -> np.ndarray:
    """The Gaussian weight of each frame ``-context .. context`` of a window in the distance, ``(2 context + 1,)``,
    normalised to a mean square of 1 (``taper`` 0: all 1)."""
    k = np.arange(-context, context + 1, dtype=np.float64)
    if taper <= 0:
        return np.ones_like(k)
    w = np.exp(-0.5 * (k / taper) ** 2)
    return w / np.sqrt((w * w).mean())


def rbf_kernel(a: np.ndarray, b: np.ndarray, gamma: float) -> np.ndarray:
    """``exp(-gamma ||a_i - b_j||^2)``, ``(len(a), len(b))``."""
    d2 = (a * a).sum(1)[:, None] + (b * b).sum(1)[None, :] - 2.0 * (a @ b.T)
    np.maximum(d2, 0.0, out=d2)
    return np.exp(-gamma * d2)


@dataclass(frozen=True, eq=False)
class KernelModel:
    """One node's kernel ridge regression from a speech window to appearance parameters.

    Attributes
    ----------
    context : int
        Frames either side of the window.
    x_mean, x_sd : ndarray, shape (D,)
        z-scoring of the stacked window, ``D = (2 context + 1) n_s``.
    support : ndarray, shape (n, D)
        The training frames' z-scored windows.
    dual : ndarray, shape (n, n_c)
        ``(K + alpha I)^-1 (C - c_mean)``.
    c_mean : ndarray, shape (n_c,)
    gamma : float
        The RBF width, already divided by ``D``.
    alpha : float
    gain : ndarray, shape (n_c,)
        Each mode's deviation from ``c_mean`` is scaled by it (1: the regression's own).
    """

    context: int
    x_mean: np.ndarray
    x_sd: np.ndarray
    support: np.ndarray
    dual: np.ndarray
    c_mean: np.ndarray
    gamma: float
    alpha: float
    gain: np.ndarray

    @property
    def n_c(self) -> int:
        return int(self.dual.shape[1])

    def predict(self, windows: np.ndarray) -> np.ndarray:
        """Appearance parameters ``(T, n_c)`` of speech windows ``(T, D)`` (:func:`stack_context` of the speech
        parameters, or :class:`~hierface_core.speech.context.ContextWindow`'s)."""
        x = np.atleast_2d(np.asarray(windows, dtype=np.float64))
        if x.shape[1] != self.support.shape[1]:
            raise ValueError(f"the kernel model takes windows of {self.support.shape[1]} values, got {x.shape[1]}")
        z = (x - self.x_mean) / self.x_sd
        return self.c_mean + (rbf_kernel(z, self.support, self.gamma) @ self.dual) * self.gain

    def to_arrays(self, prefix: str) -> dict[str, np.ndarray]:
        return {f"{prefix}.context": np.array(self.context), f"{prefix}.x_mean": self.x_mean,
                f"{prefix}.x_sd": self.x_sd, f"{prefix}.support": self.support,
                f"{prefix}.dual": self.dual, f"{prefix}.c_mean": self.c_mean,
                f"{prefix}.gamma": np.array(self.gamma), f"{prefix}.alpha": np.array(self.alpha),
                f"{prefix}.gain": self.gain}

    @classmethod
    def from_arrays(cls, a: dict, prefix: str) -> "KernelModel":
        return cls(int(a[f"{prefix}.context"]), a[f"{prefix}.x_mean"], a[f"{prefix}.x_sd"], a[f"{prefix}.support"],
                   a[f"{prefix}.dual"], a[f"{prefix}.c_mean"], float(a[f"{prefix}.gamma"]),
                   float(a[f"{prefix}.alpha"]), a[f"{prefix}.gain"])


def _correlation(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Per column, the correlation of ``a`` and ``b`` ``(n, m)`` (0 where either is constant), ``(m,)``."""
    a = a - a.mean(0)
    b = b - b.mean(0)
    den = np.sqrt((a * a).sum(0) * (b * b).sum(0))
    return np.where(den > 1e-24, (a * b).sum(0) / np.maximum(den, 1e-300), 0.0)


def _blocks(n: int, k: int) -> list[np.ndarray]:
    return [b for b in np.array_split(np.arange(n), k) if len(b)]


def fit_kernel_model(c: np.ndarray, s: np.ndarray, segments: np.ndarray | None = None, *,
                     config: KernelConfig = KernelConfig(), stage: str = "kernel", smoothing: int = 1
                     ) -> Work[tuple[KernelModel, list[dict]]]:
    """Fit one node's kernel model; choose gamma and alpha by blocked held-out error.

    Parameters
    ----------
    c : ndarray, shape (n, n_c)
        The training frames' appearance parameters.
    s : ndarray, shape (n, n_s)
        Their speech parameters (eq 5).
    segments : ndarray, shape (n,), optional
        Segment label per frame (:func:`~hierface_core.speech.context.segments_from_index` of the training
        frames): windows do not reach across a gap in the training frames.
    smoothing : int
        The model's smoothing window (frames): with ``config.gain``, the spread restored is that of the
        held-out predictions after it.

    Returns
    -------
    model, table
        The model fitted on every frame, and one ``{"gamma", "alpha", "error"}`` row per pair tried
        (the held-out squared error over the total variance; the smallest wins).
    """
    fitted = yield from fit_kernel_models({"": c}, s, segments, config=config, stage=stage, smoothing=smoothing)
    return fitted[""]


def fit_kernel_models(cs: Mapping[str, np.ndarray], s: np.ndarray, segments: np.ndarray | None = None, *,
                      config: KernelConfig = KernelConfig(), stage: str = "kernel", smoothing: int = 1
                      ) -> Work[dict[str, tuple[KernelModel, list[dict]]]]:
    """:func:`fit_kernel_model` of several nodes on the same speech: ``cs`` maps a node's name to its
    appearance parameters ``(n, n_c)``. Each node chooses its own gamma and alpha, and gets the model and
    table it would get alone, number for number; the kernel matrices and their eigendecompositions, which
    depend on the speech only, are computed once for all (the costly part: one per width and fold)."""
    s = np.asarray(s, dtype=np.float64)
    n = len(s)
    ys = {}
    for name, c in cs.items():
        c = np.asarray(c, dtype=np.float64)
        if len(c) != n:
            raise TrainingError(f"the kernel method needs speech and appearance for every frame, got {len(c)} "
                                f"frames of appearance and {n} of speech")
        ys[name] = c
    if n < 2 * config.folds:
        raise TrainingError(f"the kernel method needs at least {2 * config.folds} frames with speech and "
                            f"appearance, got {n}")
    x = stack_context(s, config.context, segments)
    mean, sd = x.mean(0), x.std(0)
    if not config.whiten:
        sd = np.full_like(sd, math.sqrt(float((sd * sd).mean())))
    sd = np.where(sd > 1e-12, sd, 1.0)
    # the frame weights divide the scale: z = (x - mean) / sd * w, the form KernelModel.predict applies
    sd = sd / np.repeat(frame_weights(config.context, config.taper), s.shape[1])
    z = (x - mean) / sd
    D = z.shape[1]
    c_means = {name: c.mean(0) for name, c in ys.items()}
    ys = {name: c - c_means[name] for name, c in ys.items()}
    blocks = _blocks(n, config.folds)
    totals = {name: float(((y - y.mean(0)) ** 2).sum()) or 1.0 for name, y in ys.items()}
    tables: dict[str, list[dict]] = {name: [] for name in ys}
    # (gamma, alpha) -> every frame's prediction by the model without its block, per node
    held_out: dict[str, dict] = {name: {} for name in ys}
    steps = len(config.gammas)
    for gi, g in enumerate(config.gammas):
        yield Progress(stage, gi, steps, f"kernel width {g:g}")
        K = rbf_kernel(z, z, g / D)
        preds = {name: {a: np.empty_like(y) for a in config.alphas} for name, y in ys.items()}
        for b in blocks:
            tr = np.setdiff1d(np.arange(n), b)
            w, V = np.linalg.eigh(K[np.ix_(tr, tr)])
            cross = K[np.ix_(b, tr)] @ V
            for name, y in ys.items():
                proj = V.T @ (y[tr] - y[tr].mean(0))
                for a in config.alphas:
                    preds[name][a][b] = y[tr].mean(0) + cross @ (proj / (w + a)[:, None])
        for name, y in ys.items():
            for a in config.alphas:
                held_out[name][g, a] = preds[name][a]
                tables[name].append({"gamma": g, "alpha": a,
                                     "error": float(((preds[name][a] - y) ** 2).sum()) / totals[name]})
    fitted, chosen = {}, []
    for name, y in ys.items():
        best = min(tables[name], key=lambda r: r["error"])
        chosen.append(f"{name + ': ' if name else ''}width {best['gamma']:g}, penalty {best['alpha']:g}")
        gamma = best["gamma"] / D
        K = rbf_kernel(z, z, gamma)
        K[np.diag_indices(n)] += best["alpha"]
        dual = np.linalg.solve(K, y)
        gain = np.ones(y.shape[1])
        if config.gain:
            # the spread of what synthesis outputs: the held-out predictions through the model's smoothing window
            p = smooth_frames(held_out[name][best["gamma"], best["alpha"]], smoothing, segments)
            gain = np.clip(y.std(0) / np.maximum(p.std(0), 1e-12), 1.0, MAX_GAIN)
            if config.gain_mode == "predictable":
                gain = 1.0 + (gain - 1.0) * np.clip(_correlation(p, y), 0.0, 1.0)
        fitted[name] = (KernelModel(config.context, mean, sd, z, dual, c_means[name], gamma, best["alpha"], gain),
                        tables[name])
    yield Progress(stage, steps, steps, "; ".join(chosen))
    return fitted
