"""Clustered speech-appearance model of one node (paper sections 4.2-4.4, eqs 6-11).

k-means splits the node's appearance parameters ``c`` into k clusters; in each cluster a
PCA of ``M = [W_c c ; s]`` (eqs 6-7) links appearance to speech. Synthesis picks the
cluster whose speech centre is nearest in Mahalanobis distance (eq 8, one covariance:
that of all training speech parameters, NOTES.md 6), finds ``d`` from the speech part of
the cluster's eigenvectors (eq 11: ``d = R_s^T (s - s_i)``, or least squares through the
pseudo-inverse of ``R_s``, NOTES.md 7), and estimates ``c`` from eq 9. ``d`` is clamped to
+-3 s.d. of the cluster's eigenvalues and ``c`` to +-3 s.d. of the cluster's own
appearance spread (NOTES.md 8).

Choosing k (NOTES.md 5): k-means error always falls as k grows, so the k and the random
start are chosen by the error of predicting ``c`` from ``s`` on training frames held out
of the fit (blocks of frames, so neighbouring frames don't leak). The table of errors is
kept in the model.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

from hierface_core.errors import ConfigError, TrainingError
from hierface_core.progress import Progress, Work, run
from hierface_core.settings import check_fields, setting

#: How a cluster predicts appearance from speech (eq 11, NOTES.md 7).
PROJECTIONS = ("paper", "lstsq")
#: Largest k of the grid.
MAX_K = 1000


CHOICES = ("hard", "soft")


@dataclass(frozen=True)
class ClusterConfig:
    """Parameters of the clustered model (defaults from the paper and NOTES.md)."""

    k_min: int = setting(5, flag="--k-min", label="Smallest k", kind="whole", low=1, high=MAX_K, stage="Clusters",
                         help="the k grid: the smallest number of clusters tried (docs/adr/0006)")
    k_max: int = setting(80, flag="--k-max", label="Largest k", kind="whole", low=1, high=MAX_K, stage="Clusters",
                         help="the k grid: the largest number of clusters tried")
    k_step: int = setting(5, flag="--k-step", label="k step", kind="whole", low=1, high=MAX_K, stage="Clusters",
                          help="the k grid's step")
    max_k_fraction: float = setting(0.1, flag="--max-k-share", label="Largest k per frame", kind="fraction",
                                    stage="Clusters", help="k never exceeds this share of the training frames")
    n_starts: int = setting(3, flag="--starts", label="Restarts per k", kind="whole", low=1, high=100,
                            stage="Clusters", help="random k-means starts per k; the k and start of lowest "
                            "held-out error are kept (docs/adr/0006)")
    cluster_variance_kept: float = setting(0.9, flag="--cluster-variance", label="Cluster variance kept",
                                           kind="fraction", stage="Clusters",
                                           help="share of the variance each cluster's joint PCA keeps (eq 7)")
    max_cluster_modes: int = setting(4, flag="--cluster-modes", label="Modes per cluster", kind="whole", low=1,
                                     high=100, stage="Clusters", help="most modes of each cluster's joint PCA")
    projection: str = setting("paper", flag="--projection", label="Projection", kind="choice", choices=PROJECTIONS,
                              stage="Clusters", override=True,
                              help="how a cluster predicts appearance from speech (eq 11): paper = the transposed "
                              "speech rows R_s^T of the cluster's eigenvectors, lstsq = their least-squares "
                              "pseudo-inverse")
    choice: str = setting("hard", flag="--choice", label="Cluster choice", kind="choice", choices=CHOICES,
                          stage="Clusters", override=True,
                          help="the cluster of each frame: hard = the nearest by speech Mahalanobis distance "
                          "(eq 8), soft = every cluster's estimate weighted by its posterior")
    d_clamp_std: float = setting(3.0, flag="--d-clamp", label="Clamp d (s.d.)", kind="number", low=0.0,
                                 low_open=True, stage="Clusters",
                                 help="d is clamped to this many standard deviations of the cluster's eigenvalues")
    c_clamp_std: float = setting(3.0, flag="--c-clamp", label="Clamp c (s.d.)", kind="number", low=0.0,
                                 low_open=True, stage="Clusters",
                                 help="c is clamped to this many standard deviations of the cluster's appearance "
                                 "spread")
    holdout_block: int = setting(25, flag="--holdout-block", label="Held-out block", kind="whole", low=1,
                                 high=10_000, unit="frames", stage="Clusters",
                                 help="frames per held-out block when choosing k")
    holdout_every: int = setting(5, flag="--holdout-every", label="Held-out spacing", kind="whole", low=2,
                                 high=1000, stage="Clusters", help="every n-th block is held out when choosing k")

    def __post_init__(self) -> None:
        """Every value range-checked before any work (ConfigError naming the option)."""
        check_fields(self)
        if self.k_max < self.k_min:
            raise ConfigError(f"the largest k (--k-max {self.k_max}) is below the smallest (--k-min {self.k_min})")

    def k_grid(self, n_frames: int) -> list[int]:
        cap = max(2, int(n_frames * self.max_k_fraction))
        grid = [k for k in range(self.k_min, self.k_max + 1, self.k_step) if k <= cap]
        if not grid:
            grid = sorted({max(2, cap // 2), max(2, (3 * cap) // 4), cap})
        return grid

    def to_dict(self) -> dict:
        return dict(self.__dict__)

    @classmethod
    def from_dict(cls, d: dict) -> "ClusterConfig":
        known = {k: v for k, v in d.items() if k in cls.__dataclass_fields__}
        return cls(**known)


@dataclass(frozen=True, eq=False)
class ClusterModel:
    """k local linear speech-appearance models of one node.

    Attributes
    ----------
    w_c : float
        The single ratio of W_c = w_c I (NOTES.md 4).
    centres : ndarray, shape (k, n_c)
        k-means centres in appearance space.
    means : ndarray, shape (k, n_c + n_s)
        Cluster means of ``M = [W_c c ; s]``.
    components : ndarray, shape (k, n_c + n_s, max_modes)
        Eigenvectors R_i, zero-padded past ``n_modes[i]``.
    eigenvalues : ndarray, shape (k, max_modes)
    n_modes : ndarray, shape (k,) int
    c_std : ndarray, shape (k, n_c)
        Spread of each cluster's appearance parameters.
    speech_precision : ndarray, shape (n_s, n_s)
        Inverse covariance of all training speech parameters (eq 8).
    sizes : ndarray, shape (k,) int
    projection : str
        "paper" (R_s^T) or "lstsq" (pseudo-inverse of R_s).
    choice : str
        "hard": the one cluster of smallest Mahalanobis distance (eq 8, the paper);
        "soft": every cluster's estimate weighted by its posterior under equal-covariance
        Gaussians, ``w_i ~ n_i exp(-D_i / 2)`` (beyond the paper; see docs/adr).
    """

    w_c: float
    centres: np.ndarray
    means: np.ndarray
    components: np.ndarray
    eigenvalues: np.ndarray
    n_modes: np.ndarray
    c_std: np.ndarray
    speech_precision: np.ndarray
    sizes: np.ndarray
    projection: str = "paper"
    d_clamp_std: float = 3.0
    c_clamp_std: float = 3.0
    choice: str = "hard"

    @property
    def k(self) -> int:
        return int(self.centres.shape[0])

    @property
    def n_c(self) -> int:
        return int(self.centres.shape[1])

    @property
    def n_s(self) -> int:
        return int(self.means.shape[1] - self.centres.shape[1])

    def labels(self, c: np.ndarray) -> np.ndarray:
        """The cluster ``(T,)`` of appearance parameters ``c`` ``(T, n_c)``: the nearest centre (k-means' rule).

        For the training frames' parameters this is the clustering they were trained with (the
        paper's Fig 3 colours).
        """
        c = np.atleast_2d(np.asarray(c, dtype=np.float64))
        d = ((c[:, None, :] - self.centres[None]) ** 2).sum(-1)
        d[:, self.sizes == 0] = np.inf
        return d.argmin(1)

    def speech_centres(self) -> np.ndarray:
        """``(k, n_s)`` speech part of each cluster mean."""
        return self.means[:, self.n_c:]

    def distances(self, s: np.ndarray) -> np.ndarray:
        """Squared Mahalanobis distance ``(T, k)`` of speech vectors to each cluster's speech centre (eq 8)."""
        s = np.atleast_2d(s)
        diff = s[:, None, :] - self.speech_centres()[None]  # (T, k, n_s)
        dist = np.einsum("tki,ij,tkj->tk", diff, self.speech_precision, diff)
        dist[:, self.sizes == 0] = np.inf
        return dist

    def choose(self, s: np.ndarray) -> np.ndarray:
        """Cluster of each speech vector ``(T, n_s)`` by eq 8; returns ``(T,)`` int."""
        return self.distances(s).argmin(axis=1)

    def posteriors(self, s: np.ndarray) -> np.ndarray:
        """``(T, k)`` cluster weights ``n_i exp(-D_i / 2)``, normalised per frame."""
        logw = -0.5 * self.distances(s) + np.log(np.maximum(self.sizes, 1e-300))
        logw -= logw.max(axis=1, keepdims=True)
        w = np.exp(logw)
        return w / w.sum(axis=1, keepdims=True)

    def predict(self, s: np.ndarray, clusters: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Appearance parameters from speech (eqs 8-11 and the clamps).

        Parameters
        ----------
        s : ndarray, shape (T, n_s)
        clusters : ndarray, shape (T,), optional
            Chosen clusters; by eq 8 if not given.

        Returns
        -------
        c : ndarray, shape (T, n_c)
        clusters : ndarray, shape (T,)
        """
        s = np.atleast_2d(np.asarray(s, dtype=np.float64))
        if clusters is None and self.choice == "soft":
            w = self.posteriors(s)
            out = np.zeros((len(s), self.n_c))
            for i in np.flatnonzero(w.max(axis=0) > 1e-6):
                c_i, _ = self.predict_in(s, i)
                out += w[:, i:i + 1] * c_i
            return out, w.argmax(axis=1)
        if clusters is None:
            clusters = self.choose(s)
        nc = self.n_c
        c_out = np.empty((len(s), nc))
        for i in np.unique(clusters):
            rows = np.flatnonzero(clusters == i)
            m = int(self.n_modes[i])
            mean_c = self.means[i, :nc]
            if m == 0:
                c_out[rows] = mean_c / self.w_c
                continue
            R = self.components[i, :, :m]
            Rc, Rs = R[:nc], R[nc:]
            ds = s[rows] - self.means[i, nc:]
            if self.projection == "lstsq":
                d = ds @ np.linalg.pinv(Rs).T
            else:
                d = ds @ Rs  # eq 11: d = R_s^T (s - s_i)
            lim = self.d_clamp_std * np.sqrt(np.maximum(self.eigenvalues[i, :m], 0))
            d = np.clip(d, -lim, lim)
            wc = mean_c + d @ Rc.T  # eq 9: W_c c = c_i + R_c d
            c = wc / self.w_c
            centre_c = mean_c / self.w_c
            spread = self.c_clamp_std * self.c_std[i]
            c_out[rows] = np.clip(c, centre_c - spread, centre_c + spread)
        return c_out, clusters

    def predict_in(self, s: np.ndarray, i: int) -> tuple[np.ndarray, np.ndarray]:
        """Estimate of ``c`` from speech ``(T, n_s)`` inside cluster ``i`` for every frame."""
        return self.predict(s, np.full(len(np.atleast_2d(s)), i))

    def to_arrays(self, prefix: str) -> dict[str, np.ndarray]:
        return {f"{prefix}.{k}": np.asarray(getattr(self, k)) for k in
                ("w_c", "centres", "means", "components", "eigenvalues", "n_modes", "c_std",
                 "speech_precision", "sizes", "d_clamp_std", "c_clamp_std")} | {
            f"{prefix}.projection": np.array(self.projection), f"{prefix}.choice": np.array(self.choice)}

    @classmethod
    def from_arrays(cls, a: dict, prefix: str) -> "ClusterModel":
        return cls(float(a[f"{prefix}.w_c"]), a[f"{prefix}.centres"], a[f"{prefix}.means"],
                   a[f"{prefix}.components"], a[f"{prefix}.eigenvalues"], a[f"{prefix}.n_modes"],
                   a[f"{prefix}.c_std"], a[f"{prefix}.speech_precision"], a[f"{prefix}.sizes"],
                   str(a[f"{prefix}.projection"]), float(a[f"{prefix}.d_clamp_std"]),
                   float(a[f"{prefix}.c_clamp_std"]), str(a[f"{prefix}.choice"]))

    def with_options(self, *, projection: str | None = None, choice: str | None = None) -> "ClusterModel":
        """A copy with another projection (eq 11 variant) or cluster choice."""
        import dataclasses

        fields = ClusterConfig.__dataclass_fields__
        if projection is not None:
            fields["projection"].metadata["setting"].check(projection)
        if choice is not None:
            fields["choice"].metadata["setting"].check(choice)
        return dataclasses.replace(self, projection=projection or self.projection, choice=choice or self.choice)


def appearance_speech_ratio(c: np.ndarray, s: np.ndarray) -> float:
    """w_c = sqrt(total speech variance / total appearance variance) (NOTES.md 4)."""
    vc = float(np.var(c, axis=0, ddof=1).sum())
    vs = float(np.var(s, axis=0, ddof=1).sum())
    if vc <= 0 or vs <= 0:
        raise TrainingError("appearance or speech parameters have no variance; is the corpus a still image "
                            "or silent?")
    return float(np.sqrt(vs / vc))


def build_cluster_model(c: np.ndarray, s: np.ndarray, labels: np.ndarray, k: int, *,
                        w_c: float, speech_precision: np.ndarray, config: ClusterConfig) -> ClusterModel:
    """Per-cluster PCA of ``[W_c c ; s]`` given cluster labels (eqs 6-7)."""
    nc, ns = c.shape[1], s.shape[1]
    M = np.concatenate([w_c * c, s], axis=1)
    max_m = max(1, config.max_cluster_modes)
    means = np.zeros((k, nc + ns))
    comps = np.zeros((k, nc + ns, max_m))
    evals = np.zeros((k, max_m))
    n_modes = np.zeros(k, dtype=np.int64)
    c_std = np.zeros((k, nc))
    sizes = np.zeros(k, dtype=np.int64)
    centres = np.zeros((k, nc))
    for i in range(k):
        members = M[labels == i]
        sizes[i] = len(members)
        if len(members) == 0:
            means[i] = np.inf  # never chosen
            centres[i] = np.inf
            continue
        means[i] = members.mean(0)
        centres[i] = c[labels == i].mean(0)
        if len(members) < 2:
            continue
        c_std[i] = c[labels == i].std(0, ddof=1)
        X = members - means[i]
        _, sv, vt = np.linalg.svd(X, full_matrices=False)
        lam = sv**2 / (len(members) - 1)
        total = lam.sum()
        if total <= 0:
            continue
        m = int(np.searchsorted(np.cumsum(lam) / total, config.cluster_variance_kept - 1e-12) + 1)
        m = min(m, max_m, len(lam))
        n_modes[i] = m
        comps[i, :, :m] = vt[:m].T
        evals[i, :m] = lam[:m]
    return ClusterModel(w_c, centres, means, comps, evals, n_modes, c_std, speech_precision, sizes,
                        config.projection, config.d_clamp_std, config.c_clamp_std, config.choice)


def _kmeans(c: np.ndarray, init: np.ndarray) -> np.ndarray:
    from sklearn.cluster import KMeans

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        km = KMeans(n_clusters=len(init), init=init, n_init=1, max_iter=300, random_state=0).fit(c)
    return km.labels_


def holdout_mask(n: int, block: int, every: int) -> np.ndarray:
    """``(n,)`` bool: True for frames held out (every ``every``-th block of ``block`` frames)."""
    blocks = np.arange(n) // block
    return (blocks % every) == (every - 1)


@dataclass(frozen=True)
class SelectionRow:
    k: int
    start: int
    error: float

    def to_dict(self) -> dict:
        return {"k": self.k, "start": self.start, "error": self.error}


def fit_clustered_model(c: np.ndarray, s: np.ndarray, *, config: ClusterConfig = ClusterConfig(),
                        seed: int = 0) -> tuple[ClusterModel, np.ndarray, list[SelectionRow]]:
    """Choose k and the start by held-out prediction error, then fit on all frames.

    See :func:`iter_fit_clustered_model` (the same, yielding progress).
    """
    return run(iter_fit_clustered_model(c, s, config=config, seed=seed))


def iter_fit_clustered_model(c: np.ndarray, s: np.ndarray, *, config: ClusterConfig = ClusterConfig(),
                             seed: int = 0, stage: str = "clusters"
                             ) -> Work[tuple[ClusterModel, np.ndarray, list[SelectionRow]]]:
    """Choose k and the start by held-out prediction error, then fit on all frames.

    Parameters
    ----------
    c : ndarray, shape (n, n_c)
        Training appearance parameters of the node.
    s : ndarray, shape (n, n_s)
        Training speech parameters of the same frames.

    Returns
    -------
    model, labels (n,), table of (k, start, held-out error)
    """
    n = len(c)
    if n < 10:
        raise TrainingError(f"only {n} usable frames: the clustered model needs at least 10 "
                            "(the paper used about 700)")
    if len(s) != n:
        raise TrainingError("appearance and speech parameters must have one row per frame")
    rng = np.random.default_rng(seed)
    w_c = appearance_speech_ratio(c, s)
    cov = np.atleast_2d(np.cov(s, rowvar=False))
    precision = np.linalg.pinv(cov)
    held = holdout_mask(n, config.holdout_block, config.holdout_every)
    if held.sum() < 2 or (~held).sum() < 4:
        held = np.zeros(n, bool)
        held[::5] = True
    fit_idx, val_idx = np.flatnonzero(~held), np.flatnonzero(held)
    total_var = float(np.var(c[val_idx], axis=0).sum()) or 1.0
    grid = config.k_grid(len(fit_idx))
    table: list[SelectionRow] = []
    best = None
    total_steps = len(grid) * config.n_starts + 1
    step = 0
    for k in grid:
        for start in range(config.n_starts):
            init_idx = rng.choice(len(fit_idx), size=k, replace=False)
            init = c[fit_idx][init_idx]
            labels = _kmeans(c[fit_idx], init)
            model = build_cluster_model(c[fit_idx], s[fit_idx], labels, k, w_c=w_c,
                                        speech_precision=precision, config=config)
            pred, _ = model.predict(s[val_idx])
            err = float(((pred - c[val_idx]) ** 2).sum(1).mean() / total_var)
            table.append(SelectionRow(k, start, err))
            if best is None or err < best[0]:
                best = (err, k, start, init)
            step += 1
            yield Progress(stage, step, total_steps, f"k={k} start {start}: held-out error {err:.3f}")
    _, k, _, init = best
    labels = _kmeans(c, init)
    model = build_cluster_model(c, s, labels, k, w_c=w_c, speech_precision=precision, config=config)
    yield Progress(stage, total_steps, total_steps, f"k={k}")
    return model, labels, table
