"""The ``hierface`` command line.

    hierface train VIDEO --landmarks LANDMARKS.json -o MODEL [--frames START:END] [--seed N]
    hierface train PROJECT.hfproj -o MODEL
    hierface synth MODEL INPUT -o OUT.mp4 [--landmarks-out L.json] [--params-out P.csv] [--size 256]
                   [--frames START:END] [--background still|loop]
    hierface info MODEL
    hierface annotate VIDEO --seed SEED.json -o OUT.json [--rounds R]
    hierface demo [-o DIR]

Errors a user can cause print one message (no traceback) and exit non-zero; Ctrl-C
stops cleanly and leaves no partial output.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
import warnings
from pathlib import Path

from . import __version__
from .errors import Cancelled, HierfaceError, InputFileError

EPILOG = "Every number the paper gives is a default; see `hierface COMMAND --help` for each parameter."


def _range(text: str) -> tuple[int, int]:
    try:
        a, b = text.split(":")
        return int(a or 0), int(b)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected START:END (end exclusive), got {text!r}") from None


def _thread_limits():
    from threadpoolctl import threadpool_limits

    return threadpool_limits(1)


def _progress():
    from .progress import ConsoleProgress

    return ConsoleProgress(sys.stderr)


# -- train ---------------------------------------------------------------------------------

def _train_config(args) -> "TrainConfig":  # noqa: F821
    from .clusters import ClusterConfig
    from .train import TrainConfig

    cl = ClusterConfig(k_min=args.k_min, k_max=args.k_max, k_step=args.k_step, n_starts=args.starts,
                       projection=args.projection, choice=args.choice)
    return TrainConfig(variance_kept=args.variance, clusters=cl, smoothing=args.smoothing, seed=args.seed,
                       speaker_normalisation=args.normalisation)


def cmd_train(args) -> int:
    from .progress import run
    from .train import TrainingInput, train

    video = Path(args.video)
    if not video.exists():
        raise InputFileError(f"video not found: {video}")
    config = _train_config(args)
    if video.suffix == ".hfproj":  # a project: its video, landmarks and hierarchy
        from .project import train_config, training_input

        if args.landmarks is not None:
            raise InputFileError("a project holds its own landmarks; drop --landmarks")
        inp = training_input(video, include_automatic=not args.confirmed_only)
        inp = TrainingInput(inp.video, inp.landmarks, args.frames)
        config = train_config(video, config)
        video = inp.video
    elif args.landmarks is None:
        raise InputFileError("give the training landmarks with --landmarks FILE.json (or a folder of .pts files), "
                             "or train a project file (.hfproj)")
    else:
        inp = TrainingInput(video, Path(args.landmarks), args.frames)
    progress = _progress()
    t = time.perf_counter()
    with _thread_limits():
        model = run(train(inp, config), progress)
        progress.close()
        with tempfile.TemporaryDirectory(prefix=".hierface-tmp-", dir=Path(args.output).resolve().parent) as tmp:
            bg = _write_background_video(model, video, Path(tmp) / "background.mp4", args.background_frames)
            model.save(args.output, background_video=bg)
    for w in model.info.get("warnings", []):
        print(f"warning: {w}", file=sys.stderr)
    print(f"trained on {model.n_train} frames in {time.perf_counter() - t:.1f} s: {args.output}")
    for name, node in model.info["nodes"].items():
        print(f"  {name}: {node['appearance_modes']} appearance modes, k={node['k']}")
    return 0


def _write_background_video(model, video: Path, out: Path, n_max: int) -> Path | None:
    """The first ``n_max`` training frames, for ``--background loop``."""
    if n_max <= 0:
        return None
    from .video import VideoWriter, iter_frames

    frames = set(int(f) for f in model.train_frames[:n_max])
    last = max(frames)
    with VideoWriter(out, fps=model.fps, size=model.image_size, crf=23) as w:
        for f, img in enumerate(iter_frames(video, 0, last + 1)):
            if f in frames:
                w.write(img)
    return out


# -- synth ---------------------------------------------------------------------------------

def cmd_synth(args) -> int:
    from .animate import SilenceWarning, SynthOptions, render_video
    from .model import HierfaceModel
    from .progress import run

    model = HierfaceModel.load(args.model)
    if args.background == "loop" and model.background_video is None:
        raise InputFileError("this model holds no background video; use --background still "
                             "(or retrain with --background-frames N)")
    audio = Path(args.input)  # decoded block by block: memory does not grow with its length
    options = SynthOptions(size=args.size, frames=args.frames, background=args.background,
                           smoothing=args.smoothing, projection=args.projection, choice=args.choice,
                           preset=args.preset, crf=args.crf)
    progress = _progress()
    t = time.perf_counter()
    with _thread_limits(), warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", SilenceWarning)
        report = run(render_video(model, audio, Path(args.output), options=options,
                                  landmarks_out=Path(args.landmarks_out) if args.landmarks_out else None,
                                  params_out=Path(args.params_out) if args.params_out else None,
                                  source_name=Path(args.input).name), progress)
    progress.close()
    for w in caught:
        if issubclass(w.category, SilenceWarning):
            print(f"warning: {w.message}", file=sys.stderr)
    dt = time.perf_counter() - t
    print(f"wrote {args.output}: {report['frames']} frames ({report['duration_s']:.1f} s) at "
          f"{report['size'][0]}x{report['size'][1]} in {dt:.1f} s ({report['frames'] / dt:.0f} frames/s)")
    return 0


# -- info ----------------------------------------------------------------------------------

def cmd_info(args) -> int:
    from .model import HierfaceModel

    model = HierfaceModel.load(args.model)
    info = model.info
    size = HierfaceModel.size_on_disk(args.model)
    if args.json:
        print(json.dumps({**info, "size_bytes": size}, indent=1))
        return 0
    inp = info.get("inputs", {})
    fr = info.get("frames", {})
    print(f"hierface model {args.model}")
    print(f"  created       {info.get('created')} by hierface {info.get('hierface_version')}, "
          f"Python {info.get('python')}")
    print(f"  video         {inp.get('video')}  sha256 {str(inp.get('video_sha256'))[:16]}...")
    print(f"  landmarks     {inp.get('landmarks')}  sha256 {str(inp.get('landmarks_sha256'))[:16]}...")
    print(f"  frames        {fr.get('used')} used ({fr.get('first')}..{fr.get('last')}), "
          f"{fr.get('skipped_without_landmarks')} skipped without landmarks; range {inp.get('frames')}")
    print(f"  image         {model.image_size[0]}x{model.image_size[1]} at {model.fps:g} frames/s")
    print(f"  speech        {info['speech']['modes']} PCA modes ({100 * info['speech']['variance_kept']:.1f}% "
          f"variance) of {model.mfcc.n_mfcc} MFCCs; normalisation {model.speaker_normalisation}")
    print(f"  smoothing     {model.smoothing} frames")
    for name, n in info["nodes"].items():
        print(f"  node {name:<8} {n['points']} points, {n['pixels']} pixels; modes: shape {n['shape_modes']} "
              f"({100 * n['shape_variance_kept']:.1f}%), texture {n['texture_modes']} "
              f"({100 * n['texture_variance_kept']:.1f}%), appearance {n['appearance_modes']} "
              f"({100 * n['appearance_variance_kept']:.1f}%)")
        print(f"                k={n['k']}, W_s r={n['shape_weight']:.3g}, W_c={n['w_c']:.3g}")
        rows = n["k_selection"]
        table = {}
        for r in rows:
            table.setdefault(r["k"], []).append(r["error"])
        print("                k selection (held-out error per start): " + "; ".join(
            f"k={k}: " + " ".join(f"{e:.3f}" for e in errs) for k, errs in table.items()))
    cfg = info.get("config", {})
    print(f"  parameters    variance kept {cfg.get('variance_kept')}, seed {cfg.get('seed')}, "
          f"clusters {json.dumps(cfg.get('clusters'))}")
    print("  packages      " + ", ".join(f"{k} {v}" for k, v in info.get("packages", {}).items()))
    for w in info.get("warnings", []):
        print(f"  warning       {w}")
    print(f"  size on disk  {size / 1e6:.1f} MB")
    return 0


# -- annotate ------------------------------------------------------------------------------

def cmd_annotate(args) -> int:
    from .annotate import AnnotateConfig, bootstrap
    from .landmarks import read_landmarks_json, write_landmarks_json
    from .progress import run

    video = Path(args.video)
    if not video.exists():
        raise InputFileError(f"video not found: {video}")
    seed = read_landmarks_json(args.seed)
    config = AnnotateConfig(profile_search="on" if args.profile_search else "auto")
    progress = _progress()
    t = time.perf_counter()
    with _thread_limits():
        out = run(bootstrap(video, seed, rounds=args.rounds, config=config), progress)
    progress.close()
    dt = time.perf_counter() - t
    write_landmarks_json(args.output, out)
    n_auto = sum(1 for s in out.states if s == "automatic")
    n_conf = sum(1 for s in out.states if s == "confirmed")
    per = f" ({1e3 * dt / n_auto:.0f} ms per frame)" if n_auto else ""
    print(f"labelled {n_auto} frames from {n_conf} confirmed in {dt:.1f} s{per}: {args.output}")
    return 0


def _rounds(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number of rounds, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError("--rounds must be at least 1")
    return value


# -- demo ----------------------------------------------------------------------------------

def cmd_demo(args) -> int:
    from .demo import run_demo

    return run_demo(Path(args.output))


# -- parser --------------------------------------------------------------------------------

def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="hierface", description="Speech-driven facial animation with a hierarchical "
                                "model (Cosker et al. 2004).", epilog=EPILOG)
    p.add_argument("--version", action="version", version=f"hierface {__version__}")
    sub = p.add_subparsers(dest="command", required=True)

    t = sub.add_parser("train", help="train a model from a landmarked video")
    t.add_argument("video", help="training video (25 frames/s, with the speaker's voice), or a project (.hfproj)")
    t.add_argument("--landmarks", help="landmark JSON (or a folder of .pts files, one per frame)")
    t.add_argument("-o", "--output", required=True, help="model folder to write")
    t.add_argument("--frames", type=_range, help="train on START:END of the video (end exclusive)")
    t.add_argument("--confirmed-only", action="store_true",
                   help="with a project: train on confirmed frames only (default: every labelled frame)")
    t.add_argument("--seed", type=int, default=0, help="k-means starts (default 0)")
    t.add_argument("--variance", type=float, default=0.98, help="variance kept by each PCA (default 0.98)")
    t.add_argument("--k-min", type=int, default=5, help="smallest k tried (default 5; see docs/adr/0006)")
    t.add_argument("--k-max", type=int, default=80, help="largest k tried (default 80, and never more than a "
                   "tenth of the frames)")
    t.add_argument("--k-step", type=int, default=5, help="step of the k grid (default 5)")
    t.add_argument("--starts", type=int, default=3, help="random k-means starts per k (default 3)")
    t.add_argument("--projection", choices=["paper", "lstsq"], default="paper", help="eq 11 (default paper)")
    t.add_argument("--choice", choices=["hard", "soft"], default="hard",
                   help="cluster choice: hard = eq 8 (default), soft = posterior-weighted")
    t.add_argument("--smoothing", type=int, default=5, help="smoothing window in frames (default 5)")
    t.add_argument("--normalisation", choices=["none", "cmvn"], default="none",
                   help="speaker normalisation of the speech features (default none)")
    t.add_argument("--background-frames", type=int, default=250,
                   help="training frames kept for --background loop (default 250; 0: none)")
    t.set_defaults(func=cmd_train)

    s = sub.add_parser("synth", help="synthesize a video of the trained speaker from new audio")
    s.add_argument("model")
    s.add_argument("input", help="audio file (wav, flac, ogg, mp3) or a video (only its audio is read)")
    s.add_argument("-o", "--output", required=True, help="output .mp4")
    s.add_argument("--landmarks-out", help="write the synthesized 82 landmarks of every frame (JSON)")
    s.add_argument("--params-out", help="write per-frame clusters and appearance parameters (CSV)")
    s.add_argument("--size", type=int, help="output's larger side in pixels (default: the training video's)")
    s.add_argument("--frames", type=_range, help="only output frames START:END")
    s.add_argument("--background", choices=["still", "loop"], default="still")
    s.add_argument("--smoothing", type=int, help="override the model's smoothing window")
    s.add_argument("--projection", choices=["paper", "lstsq"], help="override eq 11's projection")
    s.add_argument("--choice", choices=["hard", "soft"], help="override the cluster choice")
    s.add_argument("--preset", default="veryfast", help="libx264 preset (default veryfast)")
    s.add_argument("--crf", type=int, default=20, help="libx264 quality (default 20)")
    s.set_defaults(func=cmd_synth)

    i = sub.add_parser("info", help="what a model was built from and with")
    i.add_argument("model")
    i.add_argument("--json", action="store_true", help="print the full record as JSON")
    i.set_defaults(func=cmd_info)

    a = sub.add_parser("annotate", help="label every frame of a video from a few confirmed frames "
                       "(bootstrapped ASM/AAM)")
    a.add_argument("video", help="the video (or a folder of images) to label")
    a.add_argument("--seed", required=True, help="landmark JSON with some confirmed frames (other frames "
                   "\"points\": null)")
    a.add_argument("-o", "--output", required=True, help="landmark JSON to write, every frame labelled")
    a.add_argument("--rounds", type=_rounds, default=2,
                   help="labelling passes: the first from the confirmed frames, each further one from models "
                   "rebuilt with the best automatic frames (default 2)")
    a.add_argument("--profile-search", action="store_true",
                   help="run the ASM profile search before every appearance fit, also when tracking "
                   "(slower; by default only fits without a neighbouring frame use it)")
    a.set_defaults(func=cmd_annotate)

    d = sub.add_parser("demo", help="train and animate the embedded synthetic sample speaker")
    d.add_argument("-o", "--output", default="demo-output", help="folder for the demo's files (default demo-output)")
    d.set_defaults(func=cmd_demo)
    return p


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        print("\nhierface: stopped; nothing was written", file=sys.stderr)
        return 130
    except Cancelled as exc:
        print(f"hierface: {exc}", file=sys.stderr)
        return exc.exit_code
    except HierfaceError as exc:
        print(f"hierface: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except MemoryError:
        print("hierface: error: out of memory; train on fewer frames (--frames) or a smaller video",
              file=sys.stderr)
        return 3


if __name__ == "__main__":
    sys.exit(main())
