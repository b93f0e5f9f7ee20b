"""Tests of :mod:`hierface_core.speech_appearance.train` beyond the default tree.

* A NON-DEFAULT hierarchy, the paper's own example (section 5): the mouth under a jaw node under the
  whole face, trained on the embedded synthetic sample speaker (exact landmarks), saved and loaded:
  the tree, each node's points (typed out from the template's group ranges), synthesis through it and
  the merge of the means.
* The configuration's dict form and the seed: the same seed gives the same model, array for array; a
  different seed other k-means starts, hence other clusters.
* One training on the real shared clip ``cnn2/cnn2_train.mp4`` (skipped without ``../shared``, a
  failure under CI=true), and one of the ``"full"`` preset (eyes, brows, jaw and mouth nodes) on a
  stretch of it, rendered.

Trainings use a short k grid and a stretch of the sample (frames 0-400) to stay within seconds.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from _shared import shared_file
from numpy.testing import assert_allclose, assert_array_equal

from hierface_core.errors import ConfigError
from hierface_core.evaluation.metrics import r_open
from hierface_core.files.audio import load_audio
from hierface_core.files.hierarchy import ALL_GROUPS, DEFAULT_HIERARCHY, HIERARCHIES, Hierarchy, NodeSpec
from hierface_core.files.landmarks import group_indices
from hierface_core.files.pts import read_landmarks
from hierface_core.files.video import iter_frames
from hierface_core.progress import run
from hierface_core.speech.mfcc import MfccConfig
from hierface_core.speech_appearance.clusters import ClusterConfig
from hierface_core.speech_appearance.config import TrainConfig
from hierface_core.speech_appearance.model import HierfaceModel
from hierface_core.speech_appearance.train import TrainingInput
from hierface_core.synthesis.parent_approximation import merged_shapes
from hierface_core.synthesis.predict import speech_features, synthesize
from hierface_core.synthesis.render import FrameRenderer
from hierface_core.workflows.training import train

#: The template's groups as index ranges (jaw 0-16, brows 17-36, eyes 37-52, nose 53-61, lip_outer 62-73,
#: lip_inner 74-81), typed out.
JAW, LIP_OUTER, LIP_INNER = range(0, 17), range(62, 74), range(74, 82)

TREE = Hierarchy((
    NodeSpec("face", ALL_GROUPS, None, margin=0.12),
    NodeSpec("jaw", ("jaw", "lip_outer", "lip_inner"), "face", margin=0.1),
    NodeSpec("mouth", ("lip_outer", "lip_inner"), "jaw", margin=0.35),
))
FAST_CLUSTERS = ClusterConfig(k_min=5, k_max=20, k_step=5, n_starts=2)
STRETCH = (0, 400)


def _train(speaker, config: TrainConfig, frames=STRETCH) -> HierfaceModel:
    return run(train(TrainingInput(speaker.video_path, speaker.landmarks_path, frames=frames), config))


@pytest.fixture(scope="module")
def tree_config() -> TrainConfig:
    return TrainConfig(hierarchy=TREE, clusters=FAST_CLUSTERS)


@pytest.fixture(scope="module")
def tree_model(sample_speaker, tree_config):
    return _train(sample_speaker, tree_config)


@pytest.fixture(scope="module")
def tree_loaded(tree_model, tmp_path_factory):
    out = tmp_path_factory.mktemp("tree") / "model"
    tree_model.save(out)
    return HierfaceModel.load(out)


# -- a three-level tree -------------------------------------------------------------------------------


def test_a_three_level_tree_is_trained_saved_and_loaded_as_given(tree_loaded, tree_config):
    m = tree_loaded
    assert m.hierarchy == TREE
    assert list(m.nodes) == ["face", "jaw", "mouth"]
    assert {n.name: n.parent for n in m.hierarchy.nodes} == {"face": None, "jaw": "face", "mouth": "jaw"}
    assert [n.name for n in m.hierarchy.leaves_up()] == ["mouth", "jaw"]
    points = {"face": list(range(82)), "jaw": [*JAW, *LIP_OUTER, *LIP_INNER], "mouth": [*LIP_OUTER, *LIP_INNER]}
    for name, node in m.nodes.items():
        assert node.spec.points.tolist() == points[name]
        assert node.appearance.mean_shape.shape == (len(points[name]), 2)
        assert node.train_params.shape == (400, node.appearance.n_params)
        assert m.info["nodes"][name]["points"] == len(points[name])
    assert m.root.placement is None
    # Each child's points among its parent's: the jaw's are the face's own indices; the mouth's are
    # positions 17-36 of the jaw's (after its 17 jaw points).
    assert_array_equal(m.nodes["jaw"].placement.child_in_parent, points["jaw"])
    assert_array_equal(m.nodes["mouth"].placement.child_in_parent, np.arange(17, 37))
    # The report's configuration is this one.
    assert m.info["config"] == json.loads(json.dumps(tree_config.to_dict()))
    assert m.info["config"]["hierarchy"] == TREE.to_dict()


def test_with_every_node_at_its_mean_the_merged_root_is_the_root_mean_shape(tree_loaded):
    m = tree_loaded
    zeros = {name: np.zeros((1, node.appearance.n_params)) for name, node in m.nodes.items()}
    assert_allclose(merged_shapes(m, zeros, pose=np.zeros(3))[0], m.root.appearance.mean_shape, atol=1e-9)
    # Each node's eq 1 at c = 0 is its own mean.
    for node in m.nodes.values():
        assert_allclose(node.appearance.shape(np.zeros(node.appearance.n_params)), node.appearance.mean_shape,
                        atol=1e-9)


def test_synthesis_through_the_three_level_tree(tree_loaded, sample_speaker):
    """Speech in, 82 finite points out; the opening follows the truth on the frames not trained on."""
    m = tree_loaded
    truth = read_landmarks(sample_speaker.landmarks_path).points
    feats = speech_features(m, load_audio(sample_speaker.audio_path), n_frames=len(truth))
    result = synthesize(m, feats)
    assert set(result.params) == {"face", "jaw", "mouth"}
    shapes = merged_shapes(m, result.params)
    assert shapes.shape == (len(truth), 82, 2)
    assert np.isfinite(shapes).all()
    held_out = slice(STRETCH[1], None)
    assert r_open(shapes[held_out], truth[held_out]) > 0.5
    # And frames render through the three-level merge (parent-approximation twice).
    params = {name: p[100:103] for name, p in result.params.items()}
    out = FrameRenderer(m, output_size=(128, 128)).render(params)
    assert out.frames.shape == (3, 128, 128, 3)
    assert_allclose(out.shapes, merged_shapes(m, params) / 2, atol=1e-9)


# -- configuration and seeds ----------------------------------------------------------------------------


def test_train_config_defaults_round_trip_through_their_dict_form():
    """TrainConfig and its parts round trip through JSON, as a model's manifest stores them; a damaged
    or unknown setting is a ConfigError."""
    default = TrainConfig()
    d = json.loads(json.dumps(default.to_dict()))
    assert d["hierarchy"] == DEFAULT_HIERARCHY.to_dict()
    assert set(d) == {"hierarchy", "variance_kept", "speech_variance_kept", "clusters", "mfcc", "smoothing",
                      "chroma_scale", "seed", "method", "kernel", "interpolation", "speaker_norm", "detail",
                      "silence", "temporal"}
    assert "fps" not in d["mfcc"]            # the training video's rate is the model's, not a setting
    from hierface_core.speech_appearance.kernel import KernelConfig

    parts = {"hierarchy": Hierarchy.from_dict(d["hierarchy"]), "clusters": ClusterConfig.from_dict(d["clusters"]),
             "mfcc": MfccConfig.from_dict(d["mfcc"]), "kernel": KernelConfig.from_dict(d["kernel"])}
    rebuilt = TrainConfig(**{**d, **parts})
    assert rebuilt == default
    assert rebuilt.to_dict() == d
    assert (d["variance_kept"], d["smoothing"], d["seed"]) == (0.98, 5, 0)
    assert TrainConfig.from_dict(d) == default
    changed = TrainConfig.from_dict({**d, "smoothing": 7, "seed": 3})
    assert (changed.smoothing, changed.seed, changed.hierarchy) == (7, 3, DEFAULT_HIERARCHY)
    with pytest.raises(ConfigError, match="unknown training settings: colour"):
        TrainConfig.from_dict({**d, "colour": 1})
    with pytest.raises(ConfigError, match="smoothing"):
        TrainConfig.from_dict({**d, "smoothing": 0})
    with pytest.raises(ConfigError):
        TrainConfig.from_dict({**d, "hierarchy": {"nodes": "root"}})


def _arrays(model: HierfaceModel) -> dict[str, np.ndarray]:
    out = {}
    for node in model.nodes.values():
        out |= node.to_arrays()
    out |= model.speech_pca.to_arrays("speech_pca")
    return out | {"chroma": model.chroma, "background": model.background, "background_pose": model.background_pose,
                  "train_poses": model.train_poses, "train_frames": model.train_frames}


def test_the_same_seed_gives_the_same_model_array_for_array(sample_speaker, tree_model, tree_config):
    again = _train(sample_speaker, tree_config)
    a, b = _arrays(tree_model), _arrays(again)
    assert a.keys() == b.keys()
    for key in a:
        assert_array_equal(a[key], b[key], err_msg=key)
    for name in tree_model.nodes:
        assert tree_model.info["nodes"][name] == again.info["nodes"][name]


def test_a_different_seed_gives_other_clusters(sample_speaker, tree_model, tree_config):
    """The seed draws the k-means starts (and the start kept): another seed, other centres."""
    other = _train(sample_speaker, TrainConfig(hierarchy=TREE, clusters=FAST_CLUSTERS, seed=tree_config.seed + 1))
    # Everything before the clusters does not depend on the seed.
    for name in tree_model.nodes:
        assert_array_equal(other.nodes[name].train_params, tree_model.nodes[name].train_params)
    differs = [name for name in tree_model.nodes
               if tree_model.nodes[name].clusters.centres.shape != other.nodes[name].clusters.centres.shape
               or not np.array_equal(tree_model.nodes[name].clusters.centres, other.nodes[name].clusters.centres)]
    assert differs, "no node's clusters changed with the seed"
    tables = [[(r["k"], r["error"]) for r in m.info["nodes"]["face"]["k_selection"]] for m in (tree_model, other)]
    assert tables[0] != tables[1]


# -- the real shared clip -----------------------------------------------------------------------------------


def test_training_on_the_real_cnn2_clip(shared_data, tmp_path):
    """CLI defaults on 750 real frames (512x512, MediaPipe reference landmarks, not hand-checked).

    The lip-sync figure is IN-SAMPLE (the clip's own audio, which the model was trained on); it has
    been measured at about 0.55-0.8 depending on the k grid, so the floor of 0.4 only catches a broken
    pipeline, it is no measure of generalisation."""
    video = shared_file(shared_data, "cnn2/cnn2_train.mp4")
    landmarks = shared_file(shared_data, "cnn2/cnn2_train.landmarks.json")
    config = TrainConfig()
    model = run(train(TrainingInput(video, landmarks), config))
    model.save(tmp_path / "cnn2")
    m = HierfaceModel.load(tmp_path / "cnn2")
    assert m.n_train == 750 and m.image_size == (512, 512)
    assert list(m.nodes) == ["face", "mouth"]
    for name, node in m.nodes.items():
        report = m.info["nodes"][name]
        assert node.appearance.n_params >= 1 and report["appearance_modes"] == node.appearance.n_params
        for part in ("shape", "texture", "appearance"):
            assert report[f"{part}_variance_kept"] >= config.variance_kept - 1e-9, (name, part)
        # The k grid: 5, 10, ... up to a tenth of the 600 frames the selection fits (750 less every fifth
        # block of 25 held out), each with its starts.
        grid = [row["k"] for row in report["k_selection"]]
        assert sorted(set(grid)) == list(range(5, 61, 5))
        assert all(grid.count(k) == config.clusters.n_starts for k in set(grid))
        assert report["k"] in grid and report["k"] == node.clusters.k
    truth = read_landmarks(landmarks).points
    feats = speech_features(m, load_audio(video), n_frames=len(truth))
    shapes = merged_shapes(m, synthesize(m, feats).params)
    assert shapes.shape == (750, 82, 2) and np.isfinite(shapes).all()
    r = r_open(shapes, truth)
    assert r > 0.4, f"in-sample r_open {r:.3f} on cnn2"


def test_the_full_preset_on_a_stretch_of_the_real_clip(shared_data):
    """``--hierarchy full`` (face > jaw > mouth, face > eyes, face > brows) on 250 real frames: every node is
    trained and synthesized from speech, the siblings' pastes into the face are disjoint, and frames the model
    was not trained on render close to the video's own (measured: 5-6.5 grey levels, landmarks 3.3 pixels off),
    each node moving mostly its own part of the face (measured: 67-91% of the change)."""
    video = shared_file(shared_data, "cnn2/cnn2_train.mp4")
    landmarks = shared_file(shared_data, "cnn2/cnn2_train.landmarks.json")
    n = 250
    m = run(train(TrainingInput(video, landmarks, frames=(0, n)),
                  TrainConfig(hierarchy=HIERARCHIES["full"], clusters=FAST_CLUSTERS)))
    assert m.hierarchy == HIERARCHIES["full"] and list(m.nodes) == ["face", "jaw", "mouth", "eyes", "brows"]
    pasted = {name: set(m.nodes[name].placement.paste_pixels.tolist()) for name in ("jaw", "eyes", "brows")}
    assert all(pasted.values())
    for a, b in (("jaw", "eyes"), ("jaw", "brows"), ("eyes", "brows")):
        assert not pasted[a] & pasted[b], (a, b)
    truth = read_landmarks(landmarks).points
    feats = speech_features(m, load_audio(video), n_frames=n + 60)
    result = synthesize(m, feats)
    assert set(result.params) == set(m.nodes)
    for name, node in m.nodes.items():
        p = result.params[name]
        assert p.shape == (n + 60, node.appearance.n_params) and node.appearance.n_params >= 1, name
        assert np.isfinite(p).all() and np.abs(p[n:]).max() > 0, name
    frames = [n + 10, n + 30, n + 50]
    # The background as it is: fitted to the face (the default) it follows the face's outline (the brows',
    # the jaw's) out to the fixed ring of OutlineWarp, which would spread each node's change over the forehead
    # and neck.
    renderer = FrameRenderer(m, fit_background=False)
    out = renderer.render({name: p[frames] for name, p in result.params.items()})
    assert out.frames.shape == (3, 512, 512, 3) and out.frames.dtype == np.uint8
    assert np.isfinite(out.shapes).all()
    assert np.abs(out.shapes - truth[frames]).mean() < 8
    real = np.stack([f for i, f in enumerate(iter_frames(video, 0, n + 60)) if i in frames]).astype(float)
    assert np.abs(out.frames - real).mean() < 15
    # Each node's first mode at +2 s.d. (the others at their means) changes mostly its own part of the face.
    zero = {name: np.zeros((1, node.appearance.n_params)) for name, node in m.nodes.items()}
    still = renderer.render(zero).frames[0].astype(float)
    ys, xs = np.mgrid[:512, :512]
    for name in ("jaw", "mouth", "eyes", "brows"):
        app = m.nodes[name].appearance
        moved = dict(zero)
        moved[name] = np.zeros((1, app.n_params))
        moved[name][0, 0] = 2 * np.sqrt(app.combined_pca.variances[0])
        after = renderer.render(moved)
        change = np.abs(after.frames[0] - still).sum(-1)
        pts = after.shapes[0][group_indices(m.nodes[name].spec.groups)]
        lo, hi = pts.min(0) - 15, pts.max(0) + 15
        near = (xs >= lo[0]) & (xs <= hi[0]) & (ys >= lo[1]) & (ys <= hi[1])
        assert change.sum() > 0 and change[near].sum() > 0.5 * change.sum(), name
