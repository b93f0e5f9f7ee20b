"""The trained hierarchical speech-appearance model and its file.

A :class:`HierfaceModel` holds, for every hierarchy node, its appearance model, its
clustered speech-appearance model and its placement in its parent; and, for the whole
face, the speech PCA, the MFCC settings, the per-training-frame colour (I, Q at half
resolution) and photometric scale and offset, and the background. It is saved as a
folder (manifest.json + arrays.npz, see :mod:`hierface_core.store`).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .appearance import AppearanceModel
from .clusters import ClusterModel
from .errors import ModelFileError
from .hierarchy import ChildPlacement, Hierarchy, NodeSpec
from .pca import PCAModel
from .speech import MfccConfig
from .store import folder_size, load_model_files, save_model_files
from .warp import ReferenceFrame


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
    """

    spec: NodeSpec
    appearance: AppearanceModel
    clusters: ClusterModel
    outline: np.ndarray
    placement: ChildPlacement | None
    train_params: np.ndarray
    train_scale: np.ndarray
    train_offset: np.ndarray

    def to_arrays(self) -> dict[str, np.ndarray]:
        p = f"node.{self.spec.name}"
        out = self.appearance.to_arrays(f"{p}.app") | self.clusters.to_arrays(f"{p}.clusters")
        out |= {f"{p}.outline": self.outline, f"{p}.train_params": self.train_params,
                f"{p}.train_scale": self.train_scale, f"{p}.train_offset": self.train_offset}
        if self.placement is not None:
            out |= self.placement.to_arrays(f"{p}.placement")
        return out

    @classmethod
    def from_arrays(cls, spec: NodeSpec, a: dict) -> "NodeModel":
        p = f"node.{spec.name}"
        placement = (ChildPlacement.from_arrays(a, f"{p}.placement") if spec.parent is not None else None)
        return cls(spec, AppearanceModel.from_arrays(a, f"{p}.app"), ClusterModel.from_arrays(a, f"{p}.clusters"),
                   a[f"{p}.outline"], placement, a[f"{p}.train_params"], a[f"{p}.train_scale"],
                   a[f"{p}.train_offset"])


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
    speaker_normalisation : str
        "none" or "cmvn" (per-utterance cepstral mean and variance normalisation).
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
    fps : float
    smoothing : int
        Width in frames of the temporal smoothing window (1: none).
    info : dict
        Provenance and training report (shown by ``hierface info``).
    """

    hierarchy: Hierarchy
    nodes: dict[str, NodeModel]
    speech_pca: PCAModel
    mfcc: MfccConfig
    speaker_normalisation: str
    chroma_frame: ReferenceFrame
    chroma: np.ndarray
    background: np.ndarray
    background_pose: np.ndarray
    train_poses: np.ndarray
    train_frames: np.ndarray
    image_size: tuple[int, int]
    fps: float
    smoothing: int
    info: dict = field(default_factory=dict)
    background_video: Path | None = None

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
        cf = self.chroma_frame
        arrays |= {"chroma_frame.shape": cf.shape, "chroma_frame.triangles": cf.triangles,
                   "chroma_frame.size": np.array(cf.size), "chroma_frame.pixels": cf.pixels,
                   "chroma_frame.pixel_triangle": cf.pixel_triangle, "chroma_frame.barycentric": cf.barycentric,
                   "chroma_frame.pad_pixels": cf.pad_pixels, "chroma_frame.pad_sources": cf.pad_sources,
                   "chroma": self.chroma, "background": self.background, "background_pose": self.background_pose,
                   "train_poses": self.train_poses, "train_frames": self.train_frames}
        manifest = {
            "hierarchy": self.hierarchy.to_dict(),
            "mfcc": self.mfcc.to_dict(),
            "speaker_normalisation": self.speaker_normalisation,
            "image_size": list(self.image_size),
            "fps": self.fps,
            "smoothing": self.smoothing,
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
        """Read a model folder.

        Raises
        ------
        ModelFileError
        """
        manifest, a = load_model_files(path)
        try:
            hierarchy = Hierarchy.from_dict(manifest["hierarchy"])
            nodes = {spec.name: NodeModel.from_arrays(spec, a) for spec in hierarchy.nodes}
            cf = ReferenceFrame(a["chroma_frame.shape"], a["chroma_frame.triangles"],
                                tuple(int(v) for v in a["chroma_frame.size"]), a["chroma_frame.pixels"],
                                a["chroma_frame.pixel_triangle"], a["chroma_frame.barycentric"],
                                a["chroma_frame.pad_pixels"], a["chroma_frame.pad_sources"])
            bg_video = Path(path) / "background.mp4" if manifest.get("has_background_video") else None
            return cls(hierarchy, nodes, PCAModel.from_arrays(a, "speech_pca"),
                       MfccConfig.from_dict(manifest["mfcc"]), manifest.get("speaker_normalisation", "none"),
                       cf, a["chroma"], a["background"], a["background_pose"], a["train_poses"],
                       a["train_frames"], tuple(manifest["image_size"]), float(manifest["fps"]),
                       int(manifest["smoothing"]), manifest.get("info", {}),
                       bg_video if bg_video is not None and bg_video.exists() else None)
        except (KeyError, ValueError, TypeError) as exc:
            raise ModelFileError(f"{path} is incomplete or inconsistent (missing {exc}); retrain the model") from None

    @staticmethod
    def size_on_disk(path: str | os.PathLike) -> int:
        return folder_size(path)
