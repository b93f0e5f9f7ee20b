"""The configuration of training: every setting of the method, declared once (:mod:`hierface_core.settings`).

:class:`TrainConfig` holds them, with the paper's values as its defaults (:data:`PAPER`); :data:`DEFAULT_TRAINING`
is hierface's own choice beyond the paper (docs/adr/0014). :data:`TRAIN_SETTINGS` lists them by path, the options
of ``hierface train`` and the Training tab's form; :data:`OVERRIDES` those a synthesis may override.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

from hierface_core.appearance.warp import INTERPOLATIONS
from hierface_core.errors import ConfigError
from hierface_core.files.hierarchy import DEFAULT_HIERARCHY, Hierarchy
from hierface_core.settings import check_fields, setting, settings_of
from hierface_core.speech.mfcc import MfccConfig
from hierface_core.speech.normalisation import AUTO_DISTANCE_RATIO, SPEAKER_NORMS
from hierface_core.speech_appearance.clusters import ClusterConfig
from hierface_core.speech_appearance.kernel import METHODS, KernelConfig
from hierface_core.speech_appearance.temporal import TEMPORAL_MODELS

#: Widest smoothing window, in frames (4 s at 25 frames/s): the window costs its width squared.
MAX_SMOOTHING = 101


@dataclass(frozen=True)
class TrainConfig:
    """Every parameter of training; the defaults are the paper's (NOTES.md where it is silent)."""

    hierarchy: Hierarchy = DEFAULT_HIERARCHY
    variance_kept: float = setting(0.98, flag="--variance", label="Variance kept", kind="fraction",
                                   stage="Appearance",
                                   help="share of the variance each shape, texture and appearance PCA keeps (eqs 1-3)")
    speech_variance_kept: float = setting(0.98, flag="--speech-variance", label="Speech variance kept",
                                          kind="fraction", stage="Speech",
                                          help="share of the variance of the MFCCs the speech PCA keeps (eqs 4-5)")
    clusters: ClusterConfig = field(default_factory=ClusterConfig)
    mfcc: MfccConfig = field(default_factory=MfccConfig)
    smoothing: int = setting(5, flag="--smoothing", label="Smoothing", kind="whole", low=1, high=MAX_SMOOTHING,
                             unit="frames", stage="Synthesis", override=True,
                             help="temporal smoothing window in frames (1: none)")
    chroma_scale: float = setting(0.5, flag="--chroma-scale", label="Colour resolution", kind="fraction",
                                  stage="Appearance", help="resolution of the colour (I, Q) kept from the "
                                  "training frames, as a share of the texture's")
    seed: int = setting(0, flag="--seed", label="Seed", kind="whole", low=0, high=2**32 - 1, stage="Training",
                        help="random seed of the k-means starts")
    method: str = setting("paper", flag="--method", label="Method", kind="choice", choices=METHODS,
                          stage="Synthesis", override=True,
                          help="how speech predicts appearance: paper = the clusters of eqs 8-11, kernel = kernel "
                          "ridge regression from a window of speech frames (beyond the paper; docs/adr/0013)")
    kernel: KernelConfig = field(default_factory=KernelConfig)
    interpolation: str = setting("linear", flag="--interpolation", label="Interpolation", kind="choice",
                                 choices=tuple(INTERPOLATIONS), stage="Appearance",
                                 help="of every warp, at training and in rendering: linear (bilinear) or cubic "
                                 "(bicubic, keeps more of the mouth's detail; slower)")
    speaker_norm: str = setting("off", flag="--speaker-norm", label="Speaker normalisation", kind="choice",
                                choices=SPEAKER_NORMS, stage="Speech", override=True,
                                help="how a new recording's speech is brought to the training speaker's: off; on = "
                                "its cepstral mean mapped onto the training speaker's; auto = mapped when its speech "
                                f"distance to the training speaker is over {AUTO_DISTANCE_RATIO}x the speaker's own; "
                                "cmvn = every utterance, the training speech too, to mean 0 and s.d. 1 per "
                                "coefficient (chosen at training: a synthesis may switch between off, on and auto)")
    detail: bool = setting(False, flag="--detail", label="Detail layer", kind="flag", stage="Appearance",
                           help="keep each child node's detail layer, the fine texture its PCA leaves out of every "
                           "training frame, and add the nearest training frame's when rendering: teeth and lip "
                           "lines as sharp as the video's (beyond the paper; docs/adr/0014)")
    silence: bool = setting(False, flag="--silence", label="Rest in silence", kind="flag", stage="Synthesis",
                            override=True, override_help="--no-silence: ignore the model's silence model (silent "
                            "frames do not rest on the closed mouth); --silence: insist on it (a model trained "
                            "without --silence is refused)",
                            help="learn a silence threshold from the training audio (relative to each "
                            "recording's own speech level) and the speaker's closed mouth; frames of a new "
                            "recording under it rest on that mouth, entering and leaving it smoothly (beyond the "
                            "paper; docs/adr/0014)")
    temporal: str = setting("none", flag="--temporal", label="Over time", kind="choice", choices=TEMPORAL_MODELS,
                            stage="Synthesis", override=True,
                            help="the cluster choice over time: none = eq 8 frame by frame (the paper), viterbi = "
                            "an HMM over each node's clusters with the training sequence's transitions, decoded "
                            "with Viterbi (beyond the paper; docs/adr/0014)")

    def __post_init__(self) -> None:
        """Every value range-checked before any work (ConfigError naming the option)."""
        if not isinstance(self.hierarchy, Hierarchy):
            raise ConfigError(f"hierarchy must be a Hierarchy, got {type(self.hierarchy).__name__}")
        for name, kind in (("clusters", ClusterConfig), ("mfcc", MfccConfig), ("kernel", KernelConfig)):
            if not isinstance(getattr(self, name), kind):
                raise ConfigError(f"{name} must be a {kind.__name__}, got {type(getattr(self, name)).__name__}")
        check_fields(self)

    def to_dict(self) -> dict:
        return {
            "hierarchy": self.hierarchy.to_dict(), "variance_kept": self.variance_kept,
            "speech_variance_kept": self.speech_variance_kept, "clusters": self.clusters.to_dict(),
            "mfcc": {k: v for k, v in self.mfcc.to_dict().items() if k != "fps"},   # the video sets the rate
            "smoothing": self.smoothing, "chroma_scale": self.chroma_scale, "seed": self.seed,
            "method": self.method, "kernel": self.kernel.to_dict(), "interpolation": self.interpolation,
            "speaker_norm": self.speaker_norm, "detail": self.detail, "silence": self.silence,
            "temporal": self.temporal,
        }

    @classmethod
    def from_dict(cls, d: dict) -> "TrainConfig":
        """The configuration :meth:`to_dict` wrote (a model's ``info["config"]``); ConfigError when damaged."""
        if not isinstance(d, dict):
            raise ConfigError(f"a training configuration is a JSON object, got {type(d).__name__}")
        unknown = set(d) - {f.name for f in dataclasses.fields(cls)}
        if unknown:
            raise ConfigError(f"unknown training settings: {', '.join(sorted(unknown))}")
        parts = {}
        try:
            if "hierarchy" in d:
                parts["hierarchy"] = Hierarchy.from_dict(d["hierarchy"])
            if "clusters" in d:
                parts["clusters"] = ClusterConfig.from_dict(d["clusters"])
            if "mfcc" in d:
                parts["mfcc"] = MfccConfig.from_dict(d["mfcc"])
            if "kernel" in d:
                parts["kernel"] = KernelConfig.from_dict(d["kernel"])
        except (KeyError, TypeError, ValueError, AttributeError) as exc:
            raise ConfigError(f"damaged training configuration ({type(exc).__name__}: {exc})") from None
        return cls(**{**d, **parts})


#: Every setting of training, by path (``"clusters.k_min"``): the options of ``hierface train`` and the Train form.
TRAIN_SETTINGS = settings_of(TrainConfig)


#: The settings ``synth`` and ``evaluate`` may override on a trained model, by field name (``"choice"``).
OVERRIDES = {path.rpartition(".")[2]: s for path, s in TRAIN_SETTINGS.items() if s.override}


#: The paper's method exactly, with NOTES.md where it is silent: ``TrainConfig()`` (its field defaults) and
#: ``hierface train --paper``.
PAPER = TrainConfig()


#: hierface's defaults (``hierface train``, ``evaluate --cv``, the training workspace): the combination of the
#: options beyond the paper that measured best (docs/adr/0014).
DEFAULT_TRAINING = TrainConfig(method="kernel", kernel=KernelConfig(gain=True), mfcc=MfccConfig(c0=True),
                               smoothing=3, interpolation="cubic", speaker_norm="auto", detail=True)


def appearance_settings(config: TrainConfig) -> TrainConfig:
    """``config`` with what only the cluster stage uses (seed, cluster options, smoothing, the method and its
    kernel settings, a speaker mapping other than cmvn, which normalises the training speech itself) at their
    defaults: two configurations with equal appearance settings give equal :class:`AppearanceStage` on the same
    input."""
    d = TrainConfig()
    norm = config.speaker_norm if config.speaker_norm == "cmvn" else d.speaker_norm
    return dataclasses.replace(config, clusters=d.clusters, smoothing=d.smoothing, seed=d.seed, method=d.method,
                               kernel=d.kernel, speaker_norm=norm, detail=d.detail,
                               silence=d.silence, temporal=d.temporal)


def replace_config(config: TrainConfig, **changes) -> TrainConfig:
    return dataclasses.replace(config, **changes)
