"""``monocap tune``: search the DF weights on synthesized mocap windows, write a weights TOML."""

from __future__ import annotations

import argparse
import datetime
import shlex
import sys
import threading
from pathlib import Path

from tqdm import tqdm

from app.commands.eval import add_clip_arguments, load_weights_arg, resolve_clips
from recon.evaluate import MODES
from recon.tune import (FLIP_PENALTY_MM, JITTER_PENALTY_MM, best_trial, check_parameters,
                        iter_tune, make_cases, write_tuned_weights)

DESCRIPTION = f"""\
Synthesizes random windows of the clips under random cameras (azimuth, elevation,
distance, focal length), label noise and a reconstructor focal up to 20 % off, then
searches the weights of the deviation functions to minimise the mean MPJPE plus
{FLIP_PENALTY_MM:g} mm per unit of limb-flip rate, plus {JITTER_PENALTY_MM:g} mm per unit of jitter
ratio beyond 20 % off the truth's: random search around the best
point, then coordinate refinement, in log-weight space. Writes the best weights as
a TOML whose comment block records the command, clips and scores."""


def add_parser(subparsers) -> None:
    """Register ``monocap tune``."""
    p = subparsers.add_parser("tune", help="search the DF weights on synthesized mocap clips",
                              description=DESCRIPTION,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    add_clip_arguments(p)
    p.add_argument("-o", "--output", type=Path, required=True, metavar="WEIGHTS.toml",
                   help="where to write the tuned weights")
    p.add_argument("--trials", type=int, default=30, help="weight sets tried after the start (30)")
    p.add_argument("--seed", type=int, default=0, help="seeds cameras, noise, windows, search (0)")
    p.add_argument("--mode", choices=MODES, default="mtp+", help="mode to tune for (mtp+)")
    p.add_argument("--window", type=int, default=40, help="frames per tuning window (40)")
    p.add_argument("--cases-per-clip", type=int, default=1, help="windows per clip (1)")
    p.add_argument("--fps", type=float, default=20.0, help="resample the clips to this rate (20)")
    p.add_argument("--params", metavar="NAMES",
                   help="comma-separated weights to search (default: every weight of the mode "
                        "but w_position); the others keep their start values")
    p.add_argument("--start", type=Path, metavar="WEIGHTS.toml",
                   help="weights to start from (default: the shipped ones)")
    p.set_defaults(run=run)


def _start_weights(path: Path | None):
    loaded = load_weights_arg(path)
    if loaded is not None:
        return loaded
    from recon.mtp.weights import DEFAULT_WEIGHTS
    return DEFAULT_WEIGHTS


def _scores(trial) -> str:
    return (f"score {trial.score:.2f} mm (MPJPE {trial.mpjpe_mm:.2f} mm, flips "
            f"{trial.flip_rate:.2%}, jitter {trial.jitter_ratio:.2f} x truth)")


def run(args: argparse.Namespace) -> int:
    """Run the search and write the best weights."""
    if args.trials < 0:
        raise ValueError(f"--trials must be 0 or more, got {args.trials}")
    names = check_parameters(None if args.params is None else
                             [n.strip() for n in args.params.split(",") if n.strip()], args.mode)
    clips = resolve_clips(args)
    start = _start_weights(args.start)
    cancel = threading.Event()
    try:
        cases = make_cases(clips, cases_per_clip=args.cases_per_clip, window=args.window,
                           seed=args.seed, fps=args.fps, cancel=cancel)
        trials = []
        with tqdm(total=args.trials + 1, desc="tune", unit="trial", file=sys.stderr) as bar:
            for trial in iter_tune(cases, start, mode=args.mode, trials=args.trials,
                                   seed=args.seed, names=names, cancel=cancel):
                trials.append(trial)
                bar.set_postfix_str(f"best {trial.best_score:.1f} mm")
                bar.update()
    finally:
        cancel.set()
    best, first = best_trial(trials), trials[0]
    command = shlex.join(["monocap"] + sys.argv[1:])
    scores = f"start: {_scores(first)}; best: trial {best.index}, {_scores(best)}"
    clip_names = ", ".join(Path(c).stem for c in clips)
    comments = [
        "Monocap DF weights found by `monocap tune` (see recon/tune.py).",
        f"command: {command}",
        f"date: {datetime.datetime.now(datetime.timezone.utc):%Y-%m-%d %H:%M} UTC",
        f"mode: {args.mode}; tuned: {', '.join(names)}",
        f"cases: {len(cases)} windows of {args.window} frames at {args.fps:g} fps, "
        f"{args.cases_per_clip} per clip, random cameras and 0.5-1.5 px noise",
        f"clips: {clip_names}",
        scores,
    ]
    provenance = {"command": command, "clips": clip_names, "mode": args.mode,
                  "trials": str(len(trials) - 1), "scores": scores}
    write_tuned_weights(args.output, best.weights, provenance, comments)
    print(scores)
    print(f"wrote {args.output}")
    return 0
