"""The ``hierface`` command line.

    hierface train VIDEO --landmarks LANDMARKS.json -o MODEL [--frames START:END] [--seed N]
    hierface train PROJECT.hfproj -o MODEL [--hierarchy paper|jaw|full|NODES.json]
    hierface synth MODEL INPUT -o OUT.mp4 [--landmarks-out L.json] [--params-out P.csv] [--size 256]
                   [--frames START:END] [--background still|loop]
    hierface evaluate MODEL INPUT [--landmarks L.json] [--other-speaker] [--frames START:END] -o REPORT
    hierface evaluate --cv 5 VIDEO --landmarks L.json [--seeds 0,1,2] [--compare "NAME: OPTIONS"] -o REPORT
    hierface info MODEL
    hierface annotate VIDEO --landmarks SEED.json -o OUT.json [--rounds R]
    hierface demo [-o DIR] [--rebuild]

Errors a user can cause print one line (no traceback; ``--verbose`` adds the details,
such as ffmpeg's own output) and exit non-zero. Ctrl-C, SIGTERM and SIGHUP stop cleanly:
no partial output is left and child processes end with hierface. Every option is checked
before any work starts, and no command writes over its inputs or over a file or folder
hierface did not write.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import signal
import sys
import textwrap
import time
import traceback
import warnings
from pathlib import Path

from hierface_core import __version__
from hierface_core.errors import Cancelled, ConfigError, HierfaceError, InputFileError, InputWarning

EPILOG = "Every number the paper gives is a default; see `hierface COMMAND --help` for each parameter."

#: Exit code of an error inside hierface itself (a bug): EX_SOFTWARE.
EXIT_INTERNAL = 70
#: Most training frames kept for ``--background loop``.
MAX_BACKGROUND_FRAMES = 10_000


class Interrupted(KeyboardInterrupt):
    """SIGTERM or SIGHUP, raised where the program is, so that every cleanup runs as for Ctrl-C."""

    def __init__(self, signum: int):
        super().__init__(signum)
        self.signum = signum


class _StopSignals:
    """SIGINT, SIGTERM and SIGHUP while a command runs (main thread only).

    Until the command's work has returned, a signal raises where the program is
    (:class:`Interrupted`, or KeyboardInterrupt for SIGINT), so every cleanup runs and
    nothing is left. Once the work has returned its outputs are in place: a signal
    arriving then (while the last lines are printed, or while the interpreter shuts down
    after :func:`main`) stops nothing and is only noted in :attr:`late`.
    """

    #: The signals that stop a command.
    SIGNALS = tuple(s for s in (signal.SIGINT, signal.SIGTERM, getattr(signal, "SIGHUP", None)) if s is not None)

    def __init__(self):
        self.work_done = False
        self.late: int | None = None

    def __call__(self, signum, _frame):
        if self.work_done:
            self.late = self.late or signum
            return
        store = sys.modules.get("hierface_core.files.store")   # not imported: nothing is being written
        if store is not None and store.in_atomic_step():   # e.g. an output being put in place: stop right after
            store.defer_signal(signum)
            return
        if signum == signal.SIGINT:
            raise KeyboardInterrupt
        raise Interrupted(signum)

    @contextlib.contextmanager
    def installed(self, *, keep: bool):
        """These handlers for the duration; with ``keep`` (hierface run as a program) they stay after it."""
        import threading

        if threading.current_thread() is not threading.main_thread():
            yield self
            return
        # a signal hierface was started ignoring stays ignored (SIGHUP under nohup, SIGINT in a shell's
        # background job), as Python itself leaves an ignored SIGINT alone
        old = {sig: signal.signal(sig, self) for sig in self.SIGNALS if signal.getsignal(sig) is not signal.SIG_IGN}
        try:
            yield self
        finally:
            if keep:
                self.work_done = True   # main has returned, whatever its code: a later signal stops nothing
            else:
                for sig, handler in old.items():
                    signal.signal(sig, handler)


def _range(text: str) -> tuple[int, int]:
    """``START:END`` (end exclusive, START may be empty for 0) as two whole numbers, 0 <= START < END."""
    try:
        a, b = text.split(":")
        start, end = int(a or 0), int(b)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected START:END (whole numbers, end exclusive), got {text!r}") from None
    if start < 0 or end <= start:
        raise argparse.ArgumentTypeError(f"expected 0 <= START < END, got {text!r}")
    return start, end


def _bounded_int(low: int, high: int, what: str):
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a whole number of {what}, got {text!r}") from None
        if not low <= value <= high:
            raise argparse.ArgumentTypeError(f"expected {low}..{high} {what}, got {value}")
        return value
    parse.__name__ = what
    return parse


def _thread_limits():
    from threadpoolctl import threadpool_limits

    return threadpool_limits(1)


def _progress():
    from hierface_core.progress import ConsoleProgress

    return ConsoleProgress(sys.stderr)


# -- train ---------------------------------------------------------------------------------

def _train_config(args) -> "TrainConfig":  # noqa: F821
    """hierface's defaults (or the paper's, ``--paper``) with the options given on the command line on top."""
    from hierface_core.settings import given, with_values
    from hierface_core.speech_appearance.config import DEFAULT_TRAINING, PAPER, TRAIN_SETTINGS

    base = PAPER if getattr(args, "paper", None) else DEFAULT_TRAINING
    values = given(args, TRAIN_SETTINGS)
    if getattr(args, "hierarchy", None) is not None:
        values["hierarchy"] = args.hierarchy
    return with_values(base, values)


def _hierarchy(text: str):
    """``--hierarchy``: a preset's name or a JSON file of nodes, as a Hierarchy (its ConfigError as argparse's)."""
    from hierface_core.files.hierarchy import hierarchy_from_argument

    try:
        return hierarchy_from_argument(text)
    except ConfigError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _project_hierarchy(args, video: Path):
    """``args`` with the project's own hierarchy as the default of ``--hierarchy`` (a given one replaces it)."""
    if video.suffix != ".hfproj" or getattr(args, "hierarchy", None) is not None:
        return args
    from hierface_core.workflows.training import train_config

    return argparse.Namespace(**{**vars(args), "hierarchy": train_config(video).hierarchy})


def cmd_train(args) -> int:
    from hierface_core.files.outputs import check_outputs
    from hierface_core.progress import run
    from hierface_core.speech_appearance.train import TrainingInput
    from hierface_core.workflows.training import train_to_folder

    video = Path(args.video)
    if not video.exists():
        raise InputFileError(f"video not found: {video}")
    config = _train_config(_project_hierarchy(args, video))   # every option checked before any work
    inputs = {"video": video, "landmarks": args.landmarks}
    if video.suffix == ".hfproj":  # a project: its video, landmarks and hierarchy (unless --hierarchy)
        from hierface_core.files.project import project_landmarks_path
        from hierface_core.workflows.training import training_input

        if args.landmarks is not None:
            raise InputFileError("a project holds its own landmarks; drop --landmarks")
        inp = training_input(video, include_automatic=not args.confirmed_only)
        inp = TrainingInput(inp.video, inp.landmarks, args.frames, args.partial)
        inputs = {"project": video, "video": inp.video, "landmarks": project_landmarks_path(video)}
        video = inp.video
    elif args.landmarks is None:
        raise InputFileError("give the training landmarks with --landmarks FILE.json (or a folder of .pts files), "
                             "or train a project file (.hfproj)")
    else:
        inp = TrainingInput(video, Path(args.landmarks), args.frames, args.partial)
    out = Path(args.output)
    check_outputs({"-o": (out, "model")}, inputs)
    progress = _progress()
    t = time.perf_counter()
    with _thread_limits():
        try:   # the same generator as the GUI's Train (app/training/model_files.py)
            model = run(train_to_folder(inp, config, out, background_frames=args.background_frames), progress)
        finally:
            progress.close()
    for w in model.info.get("warnings", []):
        print(f"warning: {w}", file=sys.stderr)
    print(f"trained on {model.n_train} frames in {time.perf_counter() - t:.1f} s: {out}")
    from hierface_core.speech_appearance.summary import grid_edge_note

    for name, node in model.info["nodes"].items():
        print(f"  {name}: {node['appearance_modes']} appearance modes, k={node['k']}")
        note = grid_edge_note(node)
        if note:                            # the Clusters view says the same under its k curve
            print(f"    note: {note}")
    return 0


# -- synth ---------------------------------------------------------------------------------

def _synth_options(args, *, frames: bool = True):
    """The synthesis options given: the output's (``--size``, ``--background``, ...) and the overrides of the
    model's settings, as :class:`~hierface_core.synthesis.animate.SynthOptions` (checked)."""
    from hierface_core.settings import given, settings_of
    from hierface_core.speech_appearance.config import OVERRIDES
    from hierface_core.synthesis.animate import SynthOptions

    values = {**given(args, settings_of(SynthOptions)), **given(args, OVERRIDES)}
    if frames and args.frames is not None:
        values["frames"] = args.frames
    return SynthOptions(**values)


def cmd_synth(args) -> int:
    from hierface_core.files.outputs import check_outputs
    from hierface_core.progress import run
    from hierface_core.speech_appearance.model import HierfaceModel
    from hierface_core.synthesis.animate import SilenceWarning, render_video

    options = _synth_options(args)                    # every option checked before any work
    audio = Path(args.input)  # decoded block by block: memory does not grow with its length
    check_outputs({"-o": (args.output, "video"), "--landmarks-out": (args.landmarks_out, "landmarks"),
                   "--params-out": (args.params_out, "params")},
                  {"model": args.model, "input": audio})
    model = HierfaceModel.load(args.model)
    if options.background == "loop" and model.background_video is None:
        raise InputFileError("this model holds no background video; use --background still "
                             "(or retrain with --background-frames N)")
    progress = _progress()
    t = time.perf_counter()
    with _thread_limits(), warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", SilenceWarning)
        try:
            report = run(render_video(model, audio, Path(args.output), options=options,
                                      landmarks_out=Path(args.landmarks_out) if args.landmarks_out else None,
                                      params_out=Path(args.params_out) if args.params_out else None,
                                      source_name=Path(args.input).name), progress)
        finally:
            progress.close()
            _print_warnings(caught)
    dt = time.perf_counter() - t
    print(f"wrote {args.output}: {report['frames']} frames ({report['duration_s']:.1f} s) at "
          f"{report['size'][0]}x{report['size'][1]} in {dt:.1f} s ({report['frames'] / dt:.0f} frames/s)")
    return 0


def _print_warnings(caught) -> None:
    """Each warning a user should see, as one line (duplicates once)."""
    from hierface_core.synthesis.animate import SilenceWarning

    seen = set()
    for w in caught:
        if issubclass(w.category, (SilenceWarning, InputWarning)) and str(w.message) not in seen:
            seen.add(str(w.message))
            print(f"warning: {w.message}", file=sys.stderr)


# -- info ----------------------------------------------------------------------------------

def cmd_info(args) -> int:
    from hierface_core.files.store import finite_json
    from hierface_core.speech_appearance.model import HierfaceModel
    from hierface_core.speech_appearance.summary import summary_lines

    manifest = HierfaceModel.read_info(args.model)   # the manifest alone: no array is read
    size = HierfaceModel.size_on_disk(args.model)
    if args.json:
        # strict JSON: a figure that is not a number (NaN) is null, as in a report
        print(json.dumps(finite_json({**manifest.get("info", {}), "size_bytes": size}), indent=1,
                         allow_nan=False))
        return 0
    for line in summary_lines(manifest, size, args.model):
        print(line)
    return 0


# -- annotate ------------------------------------------------------------------------------

def cmd_annotate(args) -> int:
    from hierface_core.annotation.annotate import AnnotateConfig, bootstrap
    from hierface_core.files.landmarks import read_landmarks_json, write_landmarks_json
    from hierface_core.files.outputs import check_outputs
    from hierface_core.progress import run

    video = Path(args.video)
    if not video.exists():
        raise InputFileError(f"video not found: {video}")
    check_outputs({"-o": (args.output, "landmarks")}, {"video": video, "--landmarks": args.landmarks})
    seed = read_landmarks_json(args.landmarks)
    config = AnnotateConfig(profile_search="on" if args.profile_search else "auto")
    progress = _progress()
    t = time.perf_counter()
    with _thread_limits():
        try:
            out = run(bootstrap(video, seed, rounds=args.rounds, config=config), progress)
        finally:
            progress.close()
    dt = time.perf_counter() - t
    write_landmarks_json(args.output, out, output_of="annotate")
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
    if value > 20:
        raise argparse.ArgumentTypeError("--rounds must be at most 20")
    return value


# -- evaluate ------------------------------------------------------------------------------

def _seeds(text: str) -> list[int]:
    try:
        seeds = [int(v) for v in text.replace(" ", "").split(",") if v != ""]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected seeds as whole numbers separated by commas, e.g. 0,1,2; "
                                         f"got {text!r}") from None
    if not seeds or any(v < 0 or v >= 2**32 for v in seeds) or len(set(seeds)) != len(seeds):
        raise argparse.ArgumentTypeError(f"expected distinct seeds 0..2^32-1 separated by commas, got {text!r}")
    return seeds


class _CompareParser(argparse.ArgumentParser):
    """The parser of one ``--compare`` set's options: every error is one line (argparse would print its usage
    and exit, for an ambiguous prefix among others)."""

    def error(self, message):
        raise argparse.ArgumentError(None, message)


def _compare_sets(base_args, compare: list[str]) -> dict:
    """The option sets of ``--compare NAME:OPTIONS``: each the base options with its own on top."""
    import shlex

    from hierface_core.evaluation.evaluate import check_option_set_name

    parser = _CompareParser(prog="--compare", add_help=False, exit_on_error=False)
    _add_train_options(parser, seed=False)
    configs = {"default": _train_config(base_args)}
    for text in compare:
        name, sep, opts = text.partition(":")
        name = name.strip()
        if not sep or not name:
            raise ConfigError(f"--compare takes NAME: OPTIONS (e.g. \"soft: --choice soft\"), got {ascii(text)}")
        try:
            check_option_set_name(name)
        except ConfigError as exc:
            raise ConfigError(f"--compare: {exc}") from None
        if name in configs:
            raise ConfigError(f"--compare names the option set {name!r} twice (\"default\" is the options given "
                              "outside --compare)")
        try:
            extra, unknown = parser.parse_known_args(shlex.split(opts))
        except (argparse.ArgumentError, ValueError) as exc:
            raise ConfigError(f"--compare {name}: {exc}") from None
        if unknown:
            raise ConfigError(f"--compare {name}: unknown option(s) {' '.join(unknown)}; give train options "
                              "such as --choice, --smoothing, --projection, --k-min")
        merged = argparse.Namespace(**vars(base_args))
        for k, v in vars(extra).items():
            if v is not None:
                setattr(merged, k, v)
        try:
            configs[name] = _train_config(merged)
        except ConfigError as exc:
            raise ConfigError(f"--compare {name}: {exc}") from None
    return configs


def cmd_evaluate(args) -> int:
    from hierface_core.evaluation.evaluate import cross_validate, evaluate_audio, evaluate_video
    from hierface_core.evaluation.report import write_report
    from hierface_core.files.outputs import check_outputs
    from hierface_core.progress import run
    from hierface_core.settings import dest, given
    from hierface_core.speech_appearance.config import TRAIN_SETTINGS
    from hierface_core.speech_appearance.model import HierfaceModel
    from hierface_core.synthesis.animate import SynthOptions

    out = Path(args.output)
    landmarks = Path(args.landmarks) if args.landmarks else None
    if args.cv is not None:
        if len(args.inputs) != 1:
            raise ConfigError("evaluate --cv takes one video or project (it trains a model per fold), "
                              f"got {len(args.inputs)} inputs")
        if args.other_speaker or args.frames:
            raise ConfigError("--other-speaker and --frames are for one model on one clip, not with --cv")
        video = Path(args.inputs[0])
        if not video.exists():
            raise InputFileError(f"video not found: {video}")
        if vars(args).get(dest("background")) == "loop":
            raise ConfigError("--background loop is not available with --cv (the fold models keep no background "
                              "video); evaluate a trained model for it")
        # every option checked before any work; a project's hierarchy unless --hierarchy (here or in a set)
        configs = _compare_sets(_project_hierarchy(args, video), args.compare or [])
        inputs = {"video": video, "--landmarks": landmarks}
        if video.suffix == ".hfproj":
            from hierface_core.files.project import project_landmarks_path
            from hierface_core.workflows.training import training_input

            if landmarks is not None:
                raise InputFileError("a project holds its own landmarks; drop --landmarks")
            inp = training_input(video, include_automatic=not args.confirmed_only)
            inputs = {"project": video, "video": inp.video, "landmarks": project_landmarks_path(video)}
            video, landmarks = inp.video, inp.landmarks
        elif landmarks is None:
            raise InputFileError("evaluate --cv needs the video's landmarks: give --landmarks FILE.json, "
                                 "or a project (.hfproj)")
        check_outputs({"-o": (out, "report")}, inputs)
        options = SynthOptions(background="still")
        work = cross_validate(video, landmarks, n_folds=args.cv, seeds=args.seeds or [0, 1, 2], configs=configs,
                              options=options, render=not args.no_render)
    else:
        if args.compare or args.seeds:
            raise ConfigError("--compare and --seeds are for --cv (a model per fold and seed)")
        training_only = [TRAIN_SETTINGS[k].flag for k in given(args, TRAIN_SETTINGS) if not TRAIN_SETTINGS[k].override]
        training_only += [f"--{k}" for k in ("hierarchy", "paper") if getattr(args, k) is not None]
        if training_only:
            raise ConfigError(f"{training_only[0]} is a training option: it applies with --cv; a "
                              "trained model keeps the options it was trained with")
        if len(args.inputs) != 2:
            raise ConfigError("evaluate takes MODEL INPUT (a trained model and a video or sound), or --cv N VIDEO; "
                              f"got {len(args.inputs)} inputs")
        model_path, clip = Path(args.inputs[0]), Path(args.inputs[1])
        if not clip.exists():
            raise InputFileError(f"input not found: {clip}")
        options = _synth_options(args, frames=False)
        check_outputs({"-o": (out, "report")}, {"model": model_path, "input": clip, "--landmarks": landmarks})
        model = HierfaceModel.load(model_path)
        if options.background == "loop" and model.background_video is None:
            raise InputFileError("this model holds no background video; use --background still "
                                 "(or retrain with --background-frames N)")
        if landmarks is None:
            if args.other_speaker or args.frames:
                raise ConfigError("--other-speaker and --frames need the clip's landmarks (--landmarks FILE.json)")
            beside = clip.with_suffix(".landmarks.json")
            if beside.exists():
                print(f"note: {beside.name} lies beside the input; give --landmarks {beside} to score against it",
                      file=sys.stderr)
            work = evaluate_audio(model, clip, options=options, model_path=model_path,
                                  render=not args.no_render)
        else:
            work = evaluate_video(model, clip, landmarks, frames=args.frames,
                                  speaker="other" if args.other_speaker else "same", options=options,
                                  model_path=model_path, render=not args.no_render)
    progress = _progress()
    t = time.perf_counter()
    with _thread_limits():
        try:
            report = run(work, progress)
        finally:
            progress.close()
        write_report(report, out)
    from hierface_core.evaluation.report_text import summary_lines

    for line in summary_lines(report.data):
        print(line)
    print(f"wrote {out} in {time.perf_counter() - t:.1f} s (report.md, report.json and the plots)")
    return 0


# -- demo ----------------------------------------------------------------------------------

def cmd_demo(args) -> int:
    from hierface_core.sample.demo import run_demo

    return run_demo(Path(args.output), rebuild=args.rebuild).code


# -- parser --------------------------------------------------------------------------------

def _add_train_options(p: argparse.ArgumentParser, *, seed: bool = True) -> None:
    """The modelling options of ``train``, shared by ``evaluate --cv`` (without ``--seed``: it has ``--seeds``) and
    its ``--compare`` sets: every training setting of the registry, and ``--paper`` and ``--hierarchy``."""
    from hierface_core.files.hierarchy import HIERARCHIES, tree_text
    from hierface_core.settings import add_options
    from hierface_core.speech_appearance.config import DEFAULT_TRAINING, TRAIN_SETTINGS

    p.add_argument("--paper", action="store_true", default=None,
                   help="start from the paper's method and settings exactly (section 4, NOTES.md where it is silent: "
                   "--method paper, no c0, smoothing 5, linear warps, no speaker mapping, silence, detail or "
                   "Viterbi) instead of hierface's defaults; the other options given still apply, wherever they "
                   "stand (docs/adr/0014)")
    add_options(p, {k: v for k, v in TRAIN_SETTINGS.items() if seed or k != "seed"}, DEFAULT_TRAINING, grouped=True)
    p.add_argument("--hierarchy", type=_hierarchy, metavar="NAME_OR_FILE",
                   help="the tree of nodes (section 5): a preset, " + "; ".join(
                       f"{name} = {tree_text(h)}" for name, h in HIERARCHIES.items())
                   + ", or a JSON file with the list of nodes (as a model's info config.hierarchy or a project's "
                   "hierarchy); with a project (.hfproj) it replaces the project's own (default: paper, or the "
                   "project's)")


def _add_overrides(p: argparse.ArgumentParser) -> None:
    """The options of ``synth`` and ``evaluate`` (without ``--cv``) that override a trained model's settings."""
    from hierface_core.settings import add_options
    from hierface_core.speech_appearance.config import OVERRIDES

    add_options(p, OVERRIDES, overriding="the model's")


def _override_flags() -> str:
    from hierface_core.speech_appearance.config import OVERRIDES

    flags = [s.flag for s in OVERRIDES.values()]
    return ", ".join(flags[:-1]) + " and " + flags[-1]


def build_parser() -> argparse.ArgumentParser:
    from hierface_core.settings import add_options, settings_of
    from hierface_core.synthesis.animate import SynthOptions
    from hierface_core.workflows.training import BACKGROUND_FRAMES

    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("-v", "--verbose", action="store_true", default=argparse.SUPPRESS,
                        help="on an error, also print its details (ffmpeg's output, the traceback of a bug)")
    p = argparse.ArgumentParser(prog="hierface", description="Speech-driven facial animation with a hierarchical "
                                "model (Cosker et al. 2004).", epilog=EPILOG, parents=[common])
    p.add_argument("--version", action="version", version=f"hierface {__version__}")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    t = sub.add_parser("train", parents=[common], help="train a model from a landmarked video",
                       description="Train a hierarchical speech-appearance model of one speaker from a video "
                       "with landmarks on its frames (sections 3-5 of the paper).")
    t.add_argument("video", help="training video (at its own frame rate, 24-60 frames/s, with the speaker's voice), "
                   "or a project (.hfproj), "
                   "whose video, landmarks and hierarchy are used")
    t.add_argument("--landmarks", help="landmark JSON (docs/file-formats.md) or a folder of .pts files, one per "
                   "frame; not with a project")
    t.add_argument("-o", "--output", required=True, help="model folder to write; an existing folder is replaced "
                   "only if it is a hierface model")
    t.add_argument("--frames", type=_range, metavar="START:END",
                   help="train on frames START to END-1 of the video (default: all)")
    t.add_argument("--partial", action="store_true",
                   help="train even if fewer than half of the frames in the range have landmarks "
                   "(by default that is refused: the file and the video disagree, or the annotation is unfinished)")
    t.add_argument("--confirmed-only", action="store_true",
                   help="with a project: train on confirmed frames only (default: every labelled frame)")
    _add_train_options(t)
    t.add_argument("--background-frames", type=_bounded_int(0, MAX_BACKGROUND_FRAMES, "frames"),
                   default=BACKGROUND_FRAMES, help="training frames kept in the model for synth --background loop "
                   f"(default {BACKGROUND_FRAMES}; 0: none)")
    t.set_defaults(func=cmd_train)

    s = sub.add_parser("synth", parents=[common], help="synthesize a video of the trained speaker from new audio",
                       description="Animate the trained speaker from speech alone: one frame per 40 ms of audio, "
                       "H.264 with the input's audio muxed in.")
    s.add_argument("model", help="model folder written by hierface train")
    s.add_argument("input", help="audio file (wav, flac, ogg, mp3) or a video (only its audio is read)")
    s.add_argument("-o", "--output", required=True, help="output .mp4 (never one of the inputs)")
    s.add_argument("--landmarks-out", metavar="FILE.json", help="also write the synthesized 82 landmarks of every "
                   "frame (landmark JSON)")
    s.add_argument("--params-out", metavar="FILE.csv", help="also write each frame's chosen clusters and appearance "
                   "parameters (CSV)")
    s.add_argument("--frames", type=_range, metavar="START:END", help="only output frames START to END-1")
    add_options(s, settings_of(SynthOptions), SynthOptions())
    _add_overrides(s)
    s.set_defaults(func=cmd_synth)

    e = sub.add_parser("evaluate", parents=[common], help="how good a model is: a report with every figure "
                       "and the baselines beside it",
                       description=textwrap.fill("Score a model against an annotated video (its sound drives the "
                       "model, its "
                       "landmarks and frames are the truth), against another speaker's clip, or on sound alone; or "
                       "cross-validate training on one annotated video (--cv). Writes a report folder: report.md, "
                       "report.json with every figure, and PNG plots. Figures as ../shared/METRICS.md defines them. "
                       f"Without --cv, {_override_flags()} override the model's own for the "
                       f"synthesis, as in synth; the other training options apply only with --cv.", 100),
                       usage="hierface evaluate MODEL INPUT [--landmarks L.json] [--other-speaker] "
                       "[--frames START:END] [--no-render] [--background still|loop] -o REPORT\n"
                       "       hierface evaluate --cv K VIDEO_OR_PROJECT [--landmarks L.json] [--seeds 0,1,2] "
                       "[--compare \"NAME: OPTIONS\"] [TRAIN OPTIONS] [--no-render] -o REPORT",
                       epilog="examples:\n"
                       "  hierface evaluate MODEL held_out.mp4 --landmarks held_out.landmarks.json -o report\n"
                       "  hierface evaluate MODEL other.mpg --landmarks other.landmarks.json --other-speaker -o r2\n"
                       "  hierface evaluate MODEL speech.wav -o r3\n"
                       "  hierface evaluate --cv 5 clip.mp4 --landmarks clip.landmarks.json --seeds 0,1,2 "
                       "--compare \"soft: --choice soft\" -o cv",
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    e.add_argument("inputs", nargs="+", metavar="INPUTS",
                   help="a model folder and the video or sound to drive it with; with --cv, the annotated video "
                   "or a project (.hfproj)")
    e.add_argument("-o", "--output", required=True, help="report folder to write; an existing folder is replaced "
                   "only if it is a hierface report")
    e.add_argument("--landmarks", help="the input's 82-point landmarks (landmark JSON or a folder of .pts): the "
                   "truth; without them the sound alone is judged")
    e.add_argument("--other-speaker", action="store_true",
                   help="the clip shows someone else: score r_open against their own mouth, skip lip errors")
    e.add_argument("--frames", type=_range, metavar="START:END", help="only frames START to END-1 of the input")
    e.add_argument("--no-render", action="store_true",
                   help="skip rendering (no mouth sharpness, seam step or contact sheet; much faster)")
    add_options(e, {"background": settings_of(SynthOptions)["background"]})
    e.add_argument("--cv", type=_bounded_int(2, 50, "folds"), metavar="K",
                   help="blocked K-fold cross-validation (METRICS.md: 5): a model per fold and seed, trained on the "
                   "other folds, scored on its own")
    e.add_argument("--seeds", type=_seeds, help="with --cv: k-means seeds, comma-separated (default 0,1,2)")
    e.add_argument("--compare", action="append", metavar="\"NAME: OPTIONS\"",
                   help="with --cv: another option set in the same table, e.g. \"soft: --choice soft --smoothing 1\" "
                   "(repeatable; the options given outside --compare are the set called default)")
    e.add_argument("--confirmed-only", action="store_true", help="with --cv on a project: confirmed frames only")
    _add_train_options(e, seed=False)
    e.set_defaults(func=cmd_evaluate)

    i = sub.add_parser("info", parents=[common], help="what a model was built from and with",
                       description="Print what a model was built from and with (read from its manifest alone).")
    i.add_argument("model", help="model folder written by hierface train")
    i.add_argument("--json", action="store_true", help="print the full record as JSON")
    i.set_defaults(func=cmd_info)

    a = sub.add_parser("annotate", parents=[common], help="label every frame of a video from a few confirmed "
                       "frames (bootstrapped ASM/AAM)",
                       description="Label every frame of a video from a few confirmed frames (section 6).")
    a.add_argument("video", help="the video (or a folder of images) to label")
    a.add_argument("--landmarks", required=True, metavar="SEED.json",
                   help="landmark JSON with some confirmed frames (the other frames \"points\": null)")
    a.add_argument("-o", "--output", required=True, help="landmark JSON to write, every frame labelled")
    a.add_argument("--rounds", type=_rounds, default=2,
                   help="labelling passes, 1..20: the first from the confirmed frames, each further one from "
                   "models rebuilt with the best automatic frames (default 2)")
    a.add_argument("--profile-search", action="store_true",
                   help="run the ASM profile search before every appearance fit, also when tracking "
                   "(slower; by default only fits without a neighbouring frame use it)")
    a.set_defaults(func=cmd_annotate)

    d = sub.add_parser("demo", parents=[common], help="train and animate the embedded synthetic sample speaker",
                       description="Generate a synthetic sample speaker, train on it and animate a sentence the "
                       "model never heard.")
    d.add_argument("-o", "--output", default="demo-output", help="folder for the demo's files (default demo-output; "
                   "an existing folder is reused only if it is empty or an earlier demo's)")
    d.add_argument("--rebuild", action="store_true",
                   help="build the demo afresh even when the folder holds a whole demo (in a new folder beside it "
                        "when you changed its project, landmarks or model)")
    d.set_defaults(func=cmd_demo)
    return p


def _signal_name(exc: KeyboardInterrupt) -> str:
    """SIGTERM for an :class:`Interrupted` by it, SIGINT for a Ctrl-C."""
    return signal.Signals(getattr(exc, "signum", signal.SIGINT)).name


def _written_before_stop() -> str:
    """What a stopped command had already written (the outputs put in place since it started)."""
    store = sys.modules.get("hierface_core.files.store")
    done = [] if store is None else store.committed
    if not done:
        return "nothing was written"
    return "written before the stop: " + ", ".join(str(p) for p in done) + "; nothing else was written"


def _error(text: str) -> None:
    print(f"hierface: error: {text}", file=sys.stderr)


def main(argv: list[str] | None = None) -> int:
    stops = _StopSignals()
    with stops.installed(keep=argv is None), warnings.catch_warnings(record=True) as caught:
        try:
            args = build_parser().parse_args(argv)
        except KeyboardInterrupt as exc:
            print(f"\nhierface: stopped by {_signal_name(exc)}", file=sys.stderr)
            return 128 + getattr(exc, "signum", signal.SIGINT)
        verbose = bool(getattr(args, "verbose", False))
        warnings.simplefilter("always", InputWarning)

        def flush_warnings() -> None:
            """Warnings of inputs accepted as they are (a truncated file): one line each, before any error."""
            for w in caught:
                if issubclass(w.category, InputWarning):
                    print(f"warning: {w.message}", file=sys.stderr)
            caught.clear()

        store = sys.modules.get("hierface_core.files.store")
        if store is not None:
            store.committed.clear()
        try:
            code = int(args.func(args) or 0)
            stops.work_done = True   # the outputs are in place: a signal from here on stops nothing
            sys.stdout.flush()       # here, where a reader gone away (a closed pipe) is caught, not at exit
            flush_warnings()
            if stops.late is not None:
                print(f"hierface: {signal.Signals(stops.late).name} arrived after the work was done; "
                      "its outputs are complete", file=sys.stderr)
            return code
        except KeyboardInterrupt as exc:   # Ctrl-C, or an Interrupted by SIGTERM or SIGHUP
            store = sys.modules.get("hierface_core.files.store")
            if store is not None:
                store.remove_temporaries()   # any the stop caught before their writer could remove them
            flush_warnings()
            print(f"\nhierface: stopped by {_signal_name(exc)}; {_written_before_stop()}", file=sys.stderr)
            return 128 + getattr(exc, "signum", signal.SIGINT)
        except Cancelled as exc:
            flush_warnings()
            print(f"hierface: {exc}", file=sys.stderr)
            return exc.exit_code
        except HierfaceError as exc:
            flush_warnings()
            _error(str(exc))
            if exc.details:
                if verbose:
                    print(exc.details, file=sys.stderr)
                else:
                    print("hierface: (run with --verbose for the details)", file=sys.stderr)
            return exc.exit_code
        except MemoryError:
            flush_warnings()
            _error("out of memory; train on fewer frames (--frames) or a smaller video")
            return 3
        except BrokenPipeError:  # the reader of the output went away (hierface info | head): stop quietly
            with contextlib.suppress(OSError):
                os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
            return 128 + signal.SIGPIPE
        except OSError as exc:   # a file system refusal not caught nearer its cause
            flush_warnings()
            where = f" {exc.filename}" if exc.filename else ""
            _error(f"cannot access{where}: {exc.strerror or exc}")
            if verbose:
                traceback.print_exc()
            return 2
        except Exception as exc:  # noqa: BLE001 - a bug: one line, the traceback on request
            flush_warnings()
            _error(f"internal error ({type(exc).__name__}: {exc}); this is a bug in hierface, please report it"
                   + ("" if verbose else " with the output of --verbose"))
            if verbose:
                traceback.print_exc()
            return EXIT_INTERNAL


if __name__ == "__main__":
    sys.exit(main())
