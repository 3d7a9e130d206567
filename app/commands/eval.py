"""``monocap eval``: synthesize mocap clips, reconstruct them, print the metrics."""

from __future__ import annotations

import argparse
import dataclasses
import json
import shlex
import subprocess
import sys
import threading
from pathlib import Path

from tqdm import tqdm

from app.commands.synth import add_camera_arguments
from recon.atomic import write_text_atomic
from recon.evaluate import (INITS, MODES, POSE_PRIORS, EvalConditions, EvaluationError,
                            format_table, iter_evaluate, mean_rows, results_to_json)

SHARED_MOCAP = Path(__file__).resolve().parents[3] / "shared" / "mocap"
"""../shared/mocap beside the repository: the project's mocap clips."""

DESCRIPTION = """\
For each clip: synthesize 2D tracks (a camera the reconstructor never sees), then
reconstruct once per mode with the true first frame and once with --auto-init, and
score the result against the truth: 2D residual against the noise-free projections
(px), MPJPE (one rotation per clip, pelvis subtracted per frame) and PA-MPJPE (mm),
root trajectory error (mm), jitter next to the truth's (m/s^2), the limb-flip rate and
the foot slide (the ankles' median speed where the truth's stand, m/s, next to the truth's).
Prints a table per clip and the mean over clips; --json writes every number."""


def add_synth_arguments(p: argparse.ArgumentParser) -> None:
    """Add the options of the synthesized input: rate, synth's camera options, noise."""
    p.add_argument("--fps", type=float, default=20.0, help="resample the clips to this rate (20)")
    add_camera_arguments(p)
    p.add_argument("--noise-px", type=float, default=1.0, help="label noise, px (1)")
    p.add_argument("--drop-rate", type=float, default=0.0,
                   help="fraction of labels dropped at random (0)")
    p.add_argument("--seed", type=int, default=0, help="random seed of the noise (0)")
    p.add_argument("--seeds", type=_positive, default=1, metavar="N",
                   help="run every clip under N noise seeds (--seed, --seed+1, ...) and average "
                        "over all of them: one seed's mean moves by several mm (1)")


def add_clip_arguments(p: argparse.ArgumentParser) -> None:
    """Add the clip list and --all-shared."""
    p.add_argument("clips", nargs="*", type=Path, metavar="CLIP.bvh", help="mocap clips")
    p.add_argument("--all-shared", action="store_true",
                   help=f"every .bvh under {SHARED_MOCAP}")


def resolve_clips(args: argparse.Namespace) -> list[Path]:
    """Return the clips named on the command line, or every shared clip with --all-shared."""
    clips = list(args.clips)
    if args.all_shared:
        if not SHARED_MOCAP.is_dir():
            raise EvaluationError(f"--all-shared: {SHARED_MOCAP} does not exist; name the clips")
        clips += sorted(SHARED_MOCAP.rglob("*.bvh"))
    if not clips:
        raise EvaluationError("no clips: name one or more CLIP.bvh files, or give --all-shared")
    missing = [str(c) for c in clips if not c.is_file()]
    if missing:
        raise EvaluationError(f"clip(s) not found: {', '.join(missing)}")
    return clips


def _names(text: str, allowed: tuple[str, ...], what: str) -> tuple[str, ...]:
    names = tuple(n.strip() for n in text.split(",") if n.strip())
    bad = [n for n in names if n not in allowed]
    if bad or not names:
        raise argparse.ArgumentTypeError(f"unknown {what} {bad or text!r}; "
                                         f"choose from {','.join(allowed)}")
    return names


def add_parser(subparsers) -> None:
    """Register ``monocap eval``."""
    p = subparsers.add_parser("eval", help="measure the reconstructor on synthesized mocap clips",
                              description=DESCRIPTION,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    add_clip_arguments(p)
    add_synth_arguments(p)
    focal = p.add_mutually_exclusive_group()
    focal.add_argument("--recon-focal-px", type=float,
                       help="focal length the reconstructor assumes, px")
    focal.add_argument("--focal-error", type=float, default=0.2,
                       help="or: the reconstructor's focal is the true one times 1 + this (0.2)")
    p.add_argument("--modes", type=lambda s: _names(s, MODES, "mode"), default=MODES,
                   help=f"comma-separated modes ({','.join(MODES)})")
    p.add_argument("--inits", type=lambda s: _names(s, INITS, "init"), default=INITS,
                   help="comma-separated first-frame inits: true (the true 3D first frame), "
                        "auto (--auto-init) (true,auto)")
    p.add_argument("--height", type=float, default=None,
                   help="body height for auto-init, m (default: 1.75 as a guess, which mtp+ "
                        "shrinks where the clip's jumps fall faster than gravity, as "
                        "monocap reconstruct without --height); 0: each clip's true height (the "
                        "one whose default thighs and shins are the truth's, as auto-init "
                        "sizes the skeleton), as an operator who measured the subject would "
                        "give")
    p.add_argument("--pose-prior", choices=POSE_PRIORS, default="held-out",
                   help="the branch choice's prior of natural limb postures: held-out (default) "
                        "the shipped one fitted without the clip evaluated where it was fitted "
                        "to it, so that a clip is never scored with a prior that saw it; "
                        "shipped: the one fitted to every shared clip; none")
    p.add_argument("--weights", type=Path, help="DF weights TOML (default: the shipped ones)")
    p.add_argument("--json", type=Path, metavar="OUT.json", help="write all numbers here")
    p.set_defaults(run=run)


def conditions_from_args(args: argparse.Namespace) -> EvalConditions:
    """Return the evaluation conditions the command line asks for."""
    return EvalConditions(
        fps=args.fps, distance=args.distance, azimuth=args.azimuth, elevation=args.elevation,
        focal_px=args.focal_px, recon_focal_px=args.recon_focal_px,
        focal_error=args.focal_error, noise_px=args.noise_px, drop_rate=args.drop_rate,
        seed=args.seed, height=args.height, modes=tuple(args.modes), inits=tuple(args.inits),
        pose_prior=args.pose_prior)


def load_weights_arg(path: Path | None):
    """Return the weights named by --weights, or None for the shipped defaults."""
    if path is None:
        return None
    from recon.mtp.weights import load_weights
    return load_weights(path)


def code_version() -> dict:
    """Return the git commit of the checkout and the recon files changed since (if git can say)."""
    repo = Path(__file__).resolve().parents[2]
    try:
        head = subprocess.run(["git", "-C", str(repo), "rev-parse", "HEAD"], capture_output=True,
                              text=True, timeout=10, check=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(repo), "status", "--porcelain", "--", "recon"],
                               capture_output=True, text=True, timeout=10, check=True).stdout
    except (OSError, subprocess.SubprocessError):
        return {}
    return {"commit": head, "recon_uncommitted": [line[3:] for line in dirty.splitlines()]}


def _positive(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {value}")
    return value


def run(args: argparse.Namespace) -> int:
    """Run the evaluation and print its tables."""
    clips = resolve_clips(args)
    conditions = conditions_from_args(args)
    weights = load_weights_arg(args.weights)
    seeds = [conditions.seed + k for k in range(args.seeds)]
    per_clip = len(conditions.modes) * len(conditions.inits)
    results, skipped, clip_rows = [], [], []
    cancel = threading.Event()
    bar = tqdm(total=len(clips) * per_clip * len(seeds), desc="eval", unit="run",
               file=sys.stderr)

    def flush() -> None:              # the finished clip's table
        if clip_rows:
            last = clip_rows[-1]
            title = f"\n{last.clip} ({last.metrics['frames']:.0f} frames)"
            if last.out_of_view > 0:
                title += (f": {100 * last.out_of_view:.1f} % of its labels outside the "
                          "picture (the camera loses the subject there; move it back "
                          "with --distance)")
            tqdm.write(format_table(title, clip_rows), file=sys.stdout)
            clip_rows.clear()

    try:
        for seed in seeds:
            seeded = dataclasses.replace(conditions, seed=seed)
            here = []
            for result in iter_evaluate(clips, seeded, weights=weights, cancel=cancel,
                                        skipped=here):
                if len(seeds) > 1:  # each (clip, seed) is a row of its own
                    result = dataclasses.replace(result, clip=f"{result.clip} seed {seed}")
                if clip_rows and clip_rows[-1].clip != result.clip:
                    flush()
                results.append(result)
                clip_rows.append(result)
                _report_skips(here, skipped, seed if len(seeds) > 1 else None, bar)
                bar.set_postfix_str(f"{result.clip} {result.mode}/{result.init}")
                bar.update()
            _report_skips(here, skipped, seed if len(seeds) > 1 else None, bar)
        flush()
    finally:
        cancel.set()
        bar.close()
    if not results:
        print(f"monocap eval: error: no run could be made: {len(skipped)} clip(s) or inits "
              "skipped (above)", file=sys.stderr)
        return 2
    over = f"{len(clips)} clip(s)" + (f" x {len(seeds)} seeds" if len(seeds) > 1 else "")
    title = f"\nmean over {over}, each counting once (2D max: the largest)"
    if skipped:
        title += f"; {sum(k.runs for k in skipped)} skipped run(s) left out"
    print(format_table(title, mean_rows(results), show_targets=True))
    if args.json is not None:
        command = shlex.join(["monocap"] + sys.argv[1:])
        data = results_to_json(results, conditions, clips, command) | {
            "code": code_version(), "seeds": seeds}
        data["skipped"] = [dataclasses.asdict(k) for k in skipped]
        write_text_atomic(args.json, json.dumps(data, indent=1) + "\n")
    if skipped:
        runs = sum(k.runs for k in skipped)
        print(f"monocap eval: {runs} run(s) skipped and left out of the means: "
              + "; ".join(f"{k.clip} ({k.init})" for k in skipped), file=sys.stderr)
        return 1
    return 0


def _report_skips(new: list, skipped: list, seed: int | None, bar) -> None:
    """Move the runs iter_evaluate skipped from ``new`` to ``skipped``, saying why on stderr."""
    for k in new:
        if seed is not None:
            k = dataclasses.replace(k, clip=f"{k.clip} seed {seed}")
        skipped.append(k)
        what = "every run" if k.init == "all" else f"the {k.init} first frame's runs"
        tqdm.write(f"monocap eval: skipped {what} of {k.clip}: {k.reason}", file=sys.stderr)
        bar.update(k.runs)
    new.clear()
