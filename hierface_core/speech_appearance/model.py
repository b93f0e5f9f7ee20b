"""The trained hierarchical speech-appearance model and its file.

A :class:`HierfaceModel` holds, for every hierarchy node, its appearance model, its
clustered speech-appearance model and its placement in its parent; and, for the whole
face, the speech PCA, the MFCC settings, the per-training-frame colour (I, Q at half
resolution) and photometric scale and offset, and the background. It is saved as a
folder (manifest.json + arrays.npz, see :mod:`hierface_core.files.store`).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hierface_core.appearance.combined import AppearanceModel
from hierface_core.appearance.detail import DetailModel
from hierface_core.appearance.pca import PCAModel
from hierface_core.appearance.placement import ChildPlacement
from hierface_core.appearance.warp import ReferenceFrame
from hierface_core.checks import is_real_number, is_whole_number
from hierface_core.errors import HierfaceError, ModelFileError
from hierface_core.files.hierarchy import Hierarchy, NodeSpec
from hierface_core.files.landmarks import N_POINTS
from hierface_core.files.model_file import folder_size, load_model_files, read_manifest, save_model_files
from hierface_core.files.store import finite_json
from hierface_core.speech.mfcc import MfccConfig
from hierface_core.speech.silence import SilenceModel
from hierface_core.speech_appearance.clusters import CHOICES, PROJECTIONS, ClusterModel
from hierface_core.speech_appearance.config import MAX_SMOOTHING, TRAIN_SETTINGS
from hierface_core.speech_appearance.kernel import KernelModel


@dataclass(frozen=True, eq=False)
class NodeModel:
    """Everything one node needs at synthesis time.

    Attributes
    ----------
    spec : NodeSpec
    appearance : AppearanceModel
    clusters : ClusterModel
    outline : ndarray, shape (n_outline,)
        Node-local indices of the points the margin ring is built from.
    placement : ChildPlacement or None
        None for the root.
    train_params : ndarray, shape (n_train, n_c)
        Appearance parameters of the training frames.
    train_scale, train_offset : ndarray, shape (n_train,)
        Photometric normalisation of each training frame's texture.
    kernel : KernelModel or None
        The kernel method's predictor of this node's appearance from a speech window (beyond the
        paper; None in a model trained with the paper's method alone).
    detail : DetailModel or None
        A child of the root's detail layer (beyond the paper; ``--detail``): per training frame, in grey
        levels over the region of the root's frame the child covers, what the root's texture PCA cannot
        hold of that frame (:mod:`hierface_core.appearance.detail`). The renderer adds the nearest training
        frame's (:mod:`hierface_core.synthesis.detail`). None for the root, deeper nodes, and when not trained.
    """

    spec: NodeSpec
    appearance: AppearanceModel
    clusters: ClusterModel
    outline: np.ndarray
    placement: ChildPlacement | None
    train_params: np.ndarray
    train_scale: np.ndarray
    train_offset: np.ndarray
    kernel: KernelModel | None = None
    detail: DetailModel | None = None

    def to_arrays(self) -> dict[str, np.ndarray]:
        p = f"node.{self.spec.name}"
        out = self.appearance.to_arrays(f"{p}.app") | self.clusters.to_arrays(f"{p}.clusters")
        out |= {f"{p}.outline": self.outline, f"{p}.train_params": self.train_params,
                f"{p}.train_scale": self.train_scale, f"{p}.train_offset": self.train_offset}
        if self.placement is not None:
            out |= self.placement.to_arrays(f"{p}.placement")
        if self.kernel is not None:
            out |= self.kernel.to_arrays(f"{p}.kernel")
        if self.detail is not None:
            out |= self.detail.to_arrays(f"{p}.detail")
        return out

    @classmethod
    def from_arrays(cls, spec: NodeSpec, a: dict) -> "NodeModel":
        p = f"node.{spec.name}"
        placement = (ChildPlacement.from_arrays(a, f"{p}.placement") if spec.parent is not None else None)
        kernel = KernelModel.from_arrays(a, f"{p}.kernel") if f"{p}.kernel.dual" in a else None
        return cls(spec, AppearanceModel.from_arrays(a, f"{p}.app"), ClusterModel.from_arrays(a, f"{p}.clusters"),
                   a[f"{p}.outline"], placement, a[f"{p}.train_params"], a[f"{p}.train_scale"],
                   a[f"{p}.train_offset"], kernel,
                   DetailModel.from_arrays(a, f"{p}.detail") if f"{p}.detail.residuals" in a else None)


@dataclass(frozen=True, eq=False)
class HierfaceModel:
    """A trained model of one speaker.

    Attributes
    ----------
    hierarchy : Hierarchy
    nodes : dict of str to NodeModel
    speech_pca : PCAModel
        Over MFCC vectors (eqs 4-5).
    mfcc : MfccConfig
    chroma_frame : ReferenceFrame
        The root mean shape at half resolution.
    chroma : ndarray, shape (n_train, n_chroma_pixels, 2) int8
        I and Q of every training frame, shape-free.
    background : ndarray, shape (H, W, 3) uint8
        The still background (training frame nearest the mean shape).
    background_pose : ndarray, shape (3,)
        Root pose (rotation, tx, ty) of that frame.
    train_poses : ndarray, shape (n_train, 3)
        Root pose of every training frame (for the loop background).
    train_frames : ndarray, shape (n_train,)
        Video frame index of every training frame.
    image_size : (width, height)
    smoothing : int
        Width in frames of the temporal smoothing window (1: none).
    info : dict
        Provenance and training report (shown by ``hierface info``).
    background_video : Path or None
        The model's moving background (``--background loop``), when it has one.
    train_speech : ndarray, shape (n_train, n_s) float32, or None
        Speech parameters (eq 5) of every training frame (the paper's Fig 11); None in models
        written before hierface stored them.
    train_mfcc : ndarray, shape (n_train, n_mfcc) float32, or None
        The MFCCs of every training frame as analysed, before speaker normalisation (the speaker
        mapping's training mean); None in models written before hierface stored them.
    train_shapes : ndarray, shape (n_train, 82, 2) float32, or None
        The training frames' landmarks in video pixels (the baselines' targets, and the training
        speaker's opening amplitude); None in older models.
    method : str
        How speech predicts appearance: "paper" (the clusters, eqs 8-11) or "kernel" (every node's
        :class:`~hierface_core.speech_appearance.kernel.KernelModel`; the clusters still give the cluster
        shown for each frame).
    interpolation : str
        Of every warp, at training and in rendering: "linear" or "cubic"
        (:data:`~hierface_core.appearance.warp.INTERPOLATIONS`).
    speaker_norm : str
        How a recording's speech is brought to the training speaker's: "off", "on" or "auto" (its cepstral
        mean mapped onto the training speaker's, always or when its speech distance says it is someone else;
        :data:`~hierface_core.speech.normalisation.AUTO_DISTANCE_RATIO`), or "cmvn" (every utterance, the
        training speech too, normalised; :mod:`~hierface_core.speech.normalisation`).
    temporal : str
        The temporal model of the cluster choice: "none" (eq 8 frame by frame) or "viterbi" (an HMM over the
        clusters, :mod:`~hierface_core.speech_appearance.temporal`).
    silence : SilenceModel or None
        Where a recording is silent and the speaker's closed mouth it rests on there (beyond the paper;
        ``--silence``, :mod:`hierface_core.speech.silence`); None when not trained.
    train_wideband : ndarray, shape (n_train, 12) float32, or None
        The training frames' MFCCs over the recording's whole band (``wideband``,
        :func:`~hierface_core.speech.mfcc.wideband_analysis`): the nearest-frame and ridge baselines of
        ``hierface evaluate`` are fitted on them. None in a model read from format 1 (the baselines then use
        ``train_mfcc``).
    wideband : MfccConfig or None
        That analysis (a clip's frames are analysed the same way for the baselines).
    """

    hierarchy: Hierarchy
    nodes: dict[str, NodeModel]
    speech_pca: PCAModel
    mfcc: MfccConfig
    chroma_frame: ReferenceFrame
    chroma: np.ndarray
    background: np.ndarray
    background_pose: np.ndarray
    train_poses: np.ndarray
    train_frames: np.ndarray
    image_size: tuple[int, int]
    smoothing: int
    info: dict = field(default_factory=dict)
    background_video: Path | None = None
    train_speech: np.ndarray | None = None
    train_mfcc: np.ndarray | None = None
    train_shapes: np.ndarray | None = None
    method: str = "paper"
    interpolation: str = "linear"
    speaker_norm: str = "off"
    silence: SilenceModel | None = None
    temporal: str = "none"
    train_wideband: np.ndarray | None = None
    wideband: MfccConfig | None = None

    @property
    def fps(self) -> float:
        """Frames a second: the training video's, and the speech analysis' (one feature vector a frame)."""
        return self.mfcc.fps

    @property
    def mouth(self) -> str:
        """The name of the node that is the mouth (:attr:`~hierface_core.files.hierarchy.Hierarchy.mouth`)."""
        return self.hierarchy.mouth

    @property
    def context(self) -> int:
        """Speech frames either side that a frame's prediction needs (0 for the paper's method)."""
        if self.method != "kernel":
            return 0
        return max(n.kernel.context for n in self.nodes.values())

    @property
    def root(self) -> NodeModel:
        return self.nodes[self.hierarchy.root.name]

    @property
    def n_train(self) -> int:
        return int(len(self.train_frames))

    # -- persistence -----------------------------------------------------------------
    def save(self, path: str | os.PathLike, *, background_video: Path | None = None) -> None:
        """Write the model folder atomically (replacing any model already there)."""
        arrays: dict[str, np.ndarray] = {}
        for node in self.nodes.values():
            arrays |= node.to_arrays()
        arrays |= self.speech_pca.to_arrays("speech_pca")
        arrays |= self.chroma_frame.to_arrays("chroma_frame")
        arrays |= {"chroma": self.chroma, "background": self.background, "background_pose": self.background_pose,
                   "train_poses": self.train_poses, "train_frames": self.train_frames}
        if self.train_speech is not None:
            arrays["train_speech"] = np.asarray(self.train_speech, dtype=np.float32)
        if self.train_mfcc is not None:
            arrays["train_mfcc"] = np.asarray(self.train_mfcc, dtype=np.float32)
        if self.train_shapes is not None:
            arrays["train_shapes"] = np.asarray(self.train_shapes, dtype=np.float32)
        if self.train_wideband is not None:
            arrays["train_wideband"] = np.asarray(self.train_wideband, dtype=np.float32)
        if self.silence is not None:
            arrays |= self.silence.to_arrays("silence")
        manifest = {
            "hierarchy": self.hierarchy.to_dict(),
            "mfcc": self.mfcc.to_dict(),
            "image_size": list(self.image_size),
            "fps": self.fps,
            "smoothing": self.smoothing,
            "method": self.method,
            "interpolation": self.interpolation,
            "speaker_norm": self.speaker_norm,
            "temporal": self.temporal,
            "wideband": None if self.wideband is None else self.wideband.to_dict(),
            "info": self.info,
            "has_background_video": background_video is not None or self.background_video is not None,
        }
        extra = {}
        src = background_video or self.background_video
        if src is not None:
            extra["background.mp4"] = Path(src)
        save_model_files(path, manifest, arrays, extra)

    @classmethod
    def load(cls, path: str | os.PathLike) -> "HierfaceModel":
        """Read a model folder, checking every array against the others and the manifest.

        Raises
        ------
        ModelFileError
            Missing, corrupt or truncated files; arrays of the wrong shape or type;
            indices out of range; an invalid hierarchy or setting (naming the file).
        """
        manifest, a = load_model_files(path)
        where = Path(path) / "manifest.json"
        try:
            hierarchy = Hierarchy.from_dict(manifest["hierarchy"])
        except HierfaceError as exc:
            raise ModelFileError(f"{where}: its hierarchy is invalid ({exc}); retrain the model") from None
        except (KeyError, ValueError, TypeError, AttributeError, OverflowError) as exc:
            raise ModelFileError(f"{where}: its hierarchy is damaged ({type(exc).__name__}: {exc})") from None
        try:
            mfcc = MfccConfig.from_dict(manifest["mfcc"])
        except HierfaceError as exc:
            raise ModelFileError(f"{where}: {exc}") from None
        except (KeyError, ValueError, TypeError, AttributeError, OverflowError) as exc:
            raise ModelFileError(f"{where}: its speech settings are damaged ({exc})") from None
        image_size, fps, smoothing = _checked_settings(manifest, where)
        if abs(mfcc.fps - fps) > 1e-9 * fps:
            # the video's frames and the speech's frames are the same frames: 1 s of sound would be another
            # length of video
            raise ModelFileError(f"{where}: its frame rate ({fps:g} frames/s) and its speech analysis' "
                                 f"({mfcc.fps:g}) differ; the manifest is damaged, retrain the model")
        info = _checked_info(manifest, where)
        check = _ArrayCheck(Path(path) / "arrays.npz", a)
        for spec in hierarchy.nodes:
            check.node(spec, hierarchy)
        check.frame("chroma_frame")
        check.pca("speech_pca")
        try:
            nodes = {spec.name: NodeModel.from_arrays(spec, a) for spec in hierarchy.nodes}
            cf = ReferenceFrame.from_arrays(a, "chroma_frame")
            speech_pca = PCAModel.from_arrays(a, "speech_pca")
        except (KeyError, ValueError, TypeError, IndexError, OverflowError) as exc:
            raise ModelFileError(f"{path} is incomplete or inconsistent ({type(exc).__name__}: {exc}); "
                                 "retrain the model") from None
        check.whole(nodes, hierarchy, cf, speech_pca, image_size)
        if speech_pca.mean.shape[0] != mfcc.n_features:
            raise ModelFileError(f"{where}: its speech settings give {mfcc.n_features} features a frame but its "
                                 f"speech model takes {speech_pca.mean.shape[0]}; the manifest's mfcc settings are "
                                 "damaged, retrain the model")

        def setting(key: str) -> str:
            """A named setting of the manifest, one of the registry's choices for it."""
            known = TRAIN_SETTINGS[key].choices
            value = manifest.get(key)
            if not isinstance(value, str) or value not in known:      # a list or a dict is no name (nor hashable)
                raise ModelFileError(f"{where}: unknown {key} {value!r} (this hierface knows {', '.join(known)}); "
                                     "the model may be from a newer hierface")
            return value

        method, interpolation, speaker_norm, temporal = (
            setting(key) for key in ("method", "interpolation", "speaker_norm", "temporal"))
        if method == "kernel" and any(n.kernel is None for n in nodes.values()):
            raise ModelFileError(f"{where}: the model says it uses the kernel method but a node has no kernel "
                                 "model; retrain it")
        silence = None
        if "silence.threshold" in a:
            silence = SilenceModel.from_arrays(a, "silence")
            for name, node in nodes.items():
                c = silence.closed.get(name)
                if c is None or c.shape != (node.train_params.shape[1],) or not np.isfinite(c).all():
                    raise ModelFileError(f"{where}: the silence model's closed mouth of node {name} is missing or "
                                         f"not {node.train_params.shape[1]} finite numbers; retrain the model")
            if set(silence.closed) != set(nodes):
                raise ModelFileError(f"{where}: the silence model names nodes the hierarchy lacks")
        wideband, train_wideband = None, a.get("train_wideband")
        if manifest.get("wideband") is not None:
            try:
                wideband = MfccConfig.from_dict(manifest["wideband"])
            except (HierfaceError, KeyError, ValueError, TypeError, AttributeError, OverflowError) as exc:
                raise ModelFileError(f"{where}: its baselines' speech settings are damaged ({exc})") from None
        if (wideband is None) != (train_wideband is None) or (
                train_wideband is not None and train_wideband.shape != (len(a["train_frames"]), wideband.n_features)):
            raise ModelFileError(f"{where}: the baselines' speech features and their settings do not agree; the model "
                                 "is damaged, retrain it")
        bg_video = Path(path) / "background.mp4" if manifest.get("has_background_video") else None
        return cls(hierarchy, nodes, speech_pca, mfcc, cf, a["chroma"], a["background"],
                   a["background_pose"], a["train_poses"], a["train_frames"], image_size, smoothing, info,
                   bg_video if bg_video is not None and bg_video.exists() else None, a.get("train_speech"),
                   a.get("train_mfcc"), a.get("train_shapes"), method, interpolation, speaker_norm, silence,
                   temporal, train_wideband=train_wideband, wideband=wideband)

    @staticmethod
    def read_info(path: str | os.PathLike) -> dict:
        """The manifest of a model folder alone (what ``hierface info`` prints); no array is read.

        Raises
        ------
        ModelFileError
        """
        manifest = read_manifest(path)
        where = Path(path) / "manifest.json"
        _checked_settings(manifest, where)
        return {**manifest, "info": _checked_info(manifest, where)}

    @staticmethod
    def size_on_disk(path: str | os.PathLike) -> int:
        return folder_size(path)


#: The sections of a manifest's ``info`` record (what ``hierface info`` prints) and the JSON type of each.
INFO_SECTIONS = {"config": dict, "inputs": dict, "frames": dict, "nodes": dict, "speech": dict,
                 "timings_s": dict, "packages": dict, "warnings": list}


def _checked_info(manifest: dict, where: Path) -> dict:
    """The manifest's ``info`` record (ModelFileError when it is no object), without the sections that are not of
    the type :data:`INFO_SECTIONS` gives, and with NaN and infinities made null: the record only describes the
    model, so an edited part is left out (``hierface info`` prints ``?`` for it) rather than read as what it is
    not, and a report that copies it stays strict JSON."""
    info = manifest.get("info", {})
    if not isinstance(info, dict):
        raise ModelFileError(f"{where}: its 'info' record is damaged (not an object)")
    return finite_json({k: v for k, v in info.items() if k not in INFO_SECTIONS or isinstance(v, INFO_SECTIONS[k])})


#: Largest image side a model may describe, in pixels.
MAX_IMAGE_SIDE = 16384


def _checked_settings(manifest: dict, where: Path) -> tuple[tuple[int, int], float, int]:
    """``(image_size, fps, smoothing)`` of a manifest, each type- and range-checked."""

    size = manifest.get("image_size")
    if not (isinstance(size, list) and len(size) == 2
            and all(is_whole_number(v) and 0 < v <= MAX_IMAGE_SIDE for v in size)):
        raise ModelFileError(f"{where}: image_size must be two whole numbers of pixels, got {size!r}")
    fps = manifest.get("fps")
    if not (is_real_number(fps) and np.isfinite(fps) and 0 < fps <= 1000):
        raise ModelFileError(f"{where}: fps must be a number of frames per second, got {fps!r}")
    smoothing = manifest.get("smoothing")
    if not (is_whole_number(smoothing) and 1 <= smoothing <= MAX_SMOOTHING):
        raise ModelFileError(f"{where}: smoothing must be a whole number of frames in 1..{MAX_SMOOTHING}, "
                             f"got {smoothing!r}")
    return (int(size[0]), int(size[1])), float(fps), int(smoothing)


class _ArrayCheck:
    """Shape, dtype and index-range checks of a model's arrays, each failure a ModelFileError naming the file."""

    def __init__(self, where: Path, arrays: dict[str, np.ndarray]):
        self.where = where
        self.a = arrays

    def fail(self, what: str):
        raise ModelFileError(f"{self.where}: {what}; the model is damaged, retrain it")

    def get(self, name: str, ndim: int, kind: str = "f") -> np.ndarray:
        if name not in self.a:
            self.fail(f"array {name} is missing")
        x = self.a[name]
        if x.ndim != ndim:
            self.fail(f"array {name} has {x.ndim} dimensions, expected {ndim}")
        if x.dtype.kind not in kind:
            self.fail(f"array {name} is of type {x.dtype}, expected {'integers' if kind in 'iu' else 'numbers'}")
        if x.dtype.kind in "fc" and not np.isfinite(x).all():
            self.fail(f"array {name} holds NaN or infinite values")
        return x

    def shape(self, name: str, x: np.ndarray, want: tuple) -> None:
        if x.shape != tuple(want):
            self.fail(f"array {name} has shape {list(x.shape)}, expected {list(want)}")

    def index(self, name: str, x: np.ndarray, bound: int) -> None:
        if x.size and (int(x.min()) < 0 or int(x.max()) >= bound):
            self.fail(f"array {name} holds indices outside 0..{bound - 1}")

    def scalar(self, name: str, *, positive: bool = False) -> float:
        x = float(self.get(name, 0, "fiu"))
        if positive and not x > 0:
            self.fail(f"{name} must be above 0, got {x}")
        return x

    def unit_columns(self, name: str, x: np.ndarray, n: int | None = None) -> None:
        """A basis's columns (the first ``n``) have unit length, as every PCA writes them."""
        cols = x if n is None else x[:, :n]
        if cols.size and not np.allclose(np.sqrt(np.einsum("ij,ij->j", cols, cols)), 1.0, atol=1e-3):
            self.fail(f"array {name} is not an orthonormal basis (a column's length is not 1)")

    def nonnegative(self, name: str) -> None:
        x = self.a[name]
        if x.size and float(np.min(x)) < 0:
            self.fail(f"array {name} holds negative values (variances and spreads are never negative)")

    def pca(self, p: str, n_features: int | None = None) -> int:
        mean = self.get(f"{p}.mean", 1)
        comp = self.get(f"{p}.components", 2)
        if n_features is not None:
            self.shape(f"{p}.mean", mean, (n_features,))
        self.shape(f"{p}.components", comp, (mean.shape[0], comp.shape[1]))
        self.shape(f"{p}.variances", self.get(f"{p}.variances", 1), (comp.shape[1],))
        self.nonnegative(f"{p}.variances")
        if comp.shape[1] < 1:
            self.fail(f"{p} has no modes")
        self.unit_columns(f"{p}.components", comp)
        self.scalar(f"{p}.total_variance")
        return int(comp.shape[1])

    def frame(self, p: str, n_mesh: int | None = None) -> int:
        """Checks a ReferenceFrame's arrays; returns its pixel count."""
        shape = self.get(f"{p}.shape", 2)
        if shape.shape[1:] != (2,) or (n_mesh is not None and shape.shape[0] != n_mesh):
            self.fail(f"array {p}.shape has shape {list(shape.shape)}")
        tri = self.get(f"{p}.triangles", 2, "iu")
        if tri.shape[1:] != (3,) or tri.shape[0] < 1:
            self.fail(f"array {p}.triangles has shape {list(tri.shape)}, expected [m, 3]")
        self.index(f"{p}.triangles", tri, shape.shape[0])
        size = self.get(f"{p}.size", 1, "iu")
        if size.shape != (2,) or not all(0 < int(v) <= MAX_IMAGE_SIDE for v in size):
            self.fail(f"array {p}.size must be two positive sizes, got {size.tolist()}")
        n_area = int(size[0]) * int(size[1])
        if shape.size and ((shape < 0).any() or (shape[:, 0] > size[0]).any() or (shape[:, 1] > size[1]).any()):
            self.fail(f"array {p}.shape has points outside its {int(size[0])}x{int(size[1])} frame")
        pixels = self.get(f"{p}.pixels", 1, "iu")
        self.index(f"{p}.pixels", pixels, n_area)
        n = pixels.shape[0]
        pt = self.get(f"{p}.pixel_triangle", 1, "iu")
        self.shape(f"{p}.pixel_triangle", pt, (n,))
        self.index(f"{p}.pixel_triangle", pt, tri.shape[0])
        self.shape(f"{p}.barycentric", self.get(f"{p}.barycentric", 2), (n, 3))
        pad = self.get(f"{p}.pad_pixels", 1, "iu")
        self.index(f"{p}.pad_pixels", pad, n_area)
        src = self.get(f"{p}.pad_sources", 1, "iu")
        self.shape(f"{p}.pad_sources", src, pad.shape)
        self.index(f"{p}.pad_sources", src, n_area)
        return n

    def node(self, spec: NodeSpec, hierarchy: Hierarchy) -> None:
        p = f"node.{spec.name}"
        n_pts = len(spec.points)
        outline = self.get(f"{p}.outline", 1, "iu")
        self.index(f"{p}.outline", outline, n_pts)
        n_mesh = n_pts + (len(outline) if spec.margin > 0 else 0)     # the landmarks, then the margin ring
        n_pix = self.frame(f"{p}.app.frame", n_mesh)
        n_b = self.pca(f"{p}.app.shape", 2 * n_pts)
        n_t = self.pca(f"{p}.app.texture", n_pix)
        n_c = self.pca(f"{p}.app.combined", n_b + n_t)
        self.scalar(f"{p}.app.shape_weight", positive=True)
        c = f"{p}.clusters"
        centres = self.get(f"{c}.centres", 2)
        k = centres.shape[0]
        if k < 1:
            self.fail(f"{c} has no clusters")
        self.shape(f"{c}.centres", centres, (k, n_c))
        means = self.get(f"{c}.means", 2)
        n_s = means.shape[1] - n_c
        self.shape(f"{c}.means", means, (k, n_c + max(n_s, 1)))
        comp = self.get(f"{c}.components", 3)
        self.shape(f"{c}.components", comp, (k, n_c + n_s, comp.shape[2]))
        self.shape(f"{c}.eigenvalues", self.get(f"{c}.eigenvalues", 2), (k, comp.shape[2]))
        self.nonnegative(f"{c}.eigenvalues")
        n_modes = self.get(f"{c}.n_modes", 1, "iu")
        self.shape(f"{c}.n_modes", n_modes, (k,))
        self.index(f"{c}.n_modes", n_modes, comp.shape[2] + 1)
        for i in range(k):
            self.unit_columns(f"{c}.components", comp[i], int(n_modes[i]))
        self.shape(f"{c}.c_std", self.get(f"{c}.c_std", 2), (k, n_c))
        self.nonnegative(f"{c}.c_std")
        self.shape(f"{c}.speech_precision", self.get(f"{c}.speech_precision", 2), (n_s, n_s))
        self.shape(f"{c}.sizes", self.get(f"{c}.sizes", 1, "iu"), (k,))
        for name, allowed in (("projection", PROJECTIONS), ("choice", CHOICES)):
            x = self.a.get(f"{c}.{name}")
            if x is None or x.ndim != 0 or x.dtype.kind != "U" or str(x) not in allowed:
                self.fail(f"array {c}.{name} must be one of {allowed}")
        for name in ("w_c", "d_clamp_std", "c_clamp_std"):
            self.scalar(f"{c}.{name}", positive=True)
        params = self.get(f"{p}.train_params", 2)
        if params.shape[0] < 1:
            self.fail(f"array {p}.train_params holds no training frame")
        self.shape(f"{p}.train_params", params, (params.shape[0], n_c))
        for name in ("train_scale", "train_offset"):
            self.shape(f"{p}.{name}", self.get(f"{p}.{name}", 1), (params.shape[0],))
        if f"{p}.kernel.dual" in self.a:
            self.kernel(f"{p}.kernel", n_c, n_s)
        if f"{p}.detail.residuals" in self.a:  # optional: a child of the root's detail layer
            if spec.parent != hierarchy.root.name:
                self.fail(f"array {p}.detail.residuals: only a child of the root has a detail layer")
            self.detail(f"{p}.detail", params.shape[0], hierarchy.root.name)
        if spec.parent is not None:
            q = f"{p}.placement"
            parent = hierarchy[spec.parent]
            cip = self.get(f"{q}.child_in_parent", 1, "iu")
            self.shape(f"{q}.child_in_parent", cip, (n_pts,))
            self.index(f"{q}.child_in_parent", cip, len(parent.points))
            self.shape(f"{q}.to_parent", self.get(f"{q}.to_parent", 1), (3,))
            paste = self.get(f"{q}.paste_pixels", 1, "iu")
            parent_pixels = self.a.get(f"node.{parent.name}.app.frame.pixels")
            self.index(f"{q}.paste_pixels", paste, parent_pixels.shape[0] if parent_pixels is not None else 0)
            self.shape(f"{q}.paste_source", self.get(f"{q}.paste_source", 2), (paste.shape[0], 2))

    def detail(self, q: str, n_train: int, root: str) -> None:
        """A detail layer (``q`` = its prefix): pixels of the root's frame, weights in [0, 1], a row per frame."""
        pixels = self.get(f"{q}.pixels", 1, "iu")
        root_pixels = self.a.get(f"node.{root}.app.frame.pixels")
        self.index(f"{q}.pixels", pixels, root_pixels.shape[0] if root_pixels is not None else 0)
        weights = self.get(f"{q}.weights", 1)
        self.shape(f"{q}.weights", weights, pixels.shape)
        if weights.size and not (float(weights.min()) >= 0 and float(weights.max()) <= 1):
            self.fail(f"array {q}.weights holds values outside 0..1")
        self.shape(f"{q}.residuals", self.get(f"{q}.residuals", 2), (n_train, pixels.shape[0]))

    def kernel(self, q: str, n_c: int, n_s: int) -> None:
        """A node's kernel model (``q`` = its prefix): every array of one size with the others."""
        from hierface_core.speech_appearance.kernel import MAX_CONTEXT

        ctx = self.a.get(f"{q}.context")
        if ctx is None or ctx.ndim != 0 or ctx.dtype.kind not in "iu" or not 0 <= int(ctx) <= MAX_CONTEXT:
            self.fail(f"array {q}.context must be a whole number of frames in 0..{MAX_CONTEXT}")
        d = (2 * int(ctx) + 1) * n_s
        support = self.get(f"{q}.support", 2)
        n = support.shape[0]
        self.shape(f"{q}.support", support, (n, d))
        self.shape(f"{q}.dual", self.get(f"{q}.dual", 2), (n, n_c))
        self.shape(f"{q}.c_mean", self.get(f"{q}.c_mean", 1), (n_c,))
        self.shape(f"{q}.x_mean", self.get(f"{q}.x_mean", 1), (d,))
        sd = self.get(f"{q}.x_sd", 1)
        self.shape(f"{q}.x_sd", sd, (d,))
        if sd.size and float(sd.min()) <= 0:
            self.fail(f"array {q}.x_sd holds a value <= 0")
        for name in ("gamma", "alpha"):
            self.scalar(f"{q}.{name}", positive=True)
        gain = self.get(f"{q}.gain", 1)
        self.shape(f"{q}.gain", gain, (n_c,))
        if gain.size and float(gain.min()) <= 0:
            self.fail(f"array {q}.gain holds a value <= 0")

    def whole(self, nodes: dict, hierarchy: Hierarchy, chroma_frame: ReferenceFrame, speech_pca: PCAModel,
              image_size: tuple[int, int]) -> None:
        root = nodes[hierarchy.root.name]
        if chroma_frame.shape.shape != root.appearance.frame.shape.shape:
            self.fail(f"the chroma frame's mesh has {len(chroma_frame.shape)} points, the root's "
                      f"{len(root.appearance.frame.shape)}")
        n_train = root.train_params.shape[0]
        for name, node in nodes.items():
            if node.train_params.shape[0] != n_train:
                self.fail(f"node {name} has {node.train_params.shape[0]} training frames, the root {n_train}")
            if node.clusters.n_s != speech_pca.n_components:
                self.fail(f"node {name}'s clusters have {node.clusters.n_s} speech parameters, the speech "
                          f"model {speech_pca.n_components}")
        self.shape("chroma", self.get("chroma", 3, "i"), (n_train, chroma_frame.n_pixels, 2))
        w, h = image_size
        bg = self.get("background", 3, "u")
        self.shape("background", bg, (h, w, 3))
        self.shape("background_pose", self.get("background_pose", 1), (3,))
        self.shape("train_poses", self.get("train_poses", 2), (n_train, 3))
        frames = self.get("train_frames", 1, "iu")
        self.shape("train_frames", frames, (n_train,))
        if "train_speech" in self.a:  # optional: models written before it was stored lack it
            self.shape("train_speech", self.get("train_speech", 2), (n_train, speech_pca.n_components))
        if "train_mfcc" in self.a:  # optional, as train_speech
            mfcc = self.get("train_mfcc", 2)
            self.shape("train_mfcc", mfcc, (n_train, mfcc.shape[1]))
            if not np.isfinite(mfcc).all():
                self.fail("array train_mfcc holds NaN or infinite values")
        if "train_shapes" in self.a:
            self.shape("train_shapes", self.get("train_shapes", 3), (n_train, N_POINTS, 2))
            if not np.isfinite(self.a["train_shapes"]).all():
                self.fail("array train_shapes holds NaN or infinite values")
        if "train_wideband" in self.a:
            wide = self.get("train_wideband", 2)
            self.shape("train_wideband", wide, (n_train, wide.shape[1]))
            if not np.isfinite(wide).all():
                self.fail("array train_wideband holds NaN or infinite values")
        if frames.size and int(frames.min()) < 0:
            self.fail("array train_frames holds negative frame numbers")
