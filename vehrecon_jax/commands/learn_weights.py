"""``vehrecon learn-weights``: the relative weights of the energy terms, learned on rendered scenes.

Argument parsing only; the learning is :func:`vehrecon_jax.runs.term_weights.learn_term_weights`
(its module documents the rounds, the outputs and the split check).
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
from pathlib import Path

from vehrecon_jax.commands import SUMMARIES, output_file
from vehrecon_jax.config import VARIANTS
from vehrecon_jax.inference.wrong_states import MIN_HEADING_DEG, MIN_POSITION_M
from vehrecon_jax.runs.term_weights import (
    SELECT_BY,
    LearningSettings,
    check_split,
    learn_term_weights,
    weight_field,
    write_outputs,
)


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "learn-weights",
        help=SUMMARIES["learn-weights"],
        description="Learn the energy's term weights (the paper's future work) by ranking each "
        "vehicle's true state against wrong ones (perturbed poses, front/back flips, the "
        "sampler's own estimates): a convex softmax ranking loss, rounds of fresh hard "
        "negatives, bootstrap intervals. Use rendered scenes of the learning part only.",
    )
    parser.add_argument("--root", type=Path, required=True, help="KITTI-layout scenes with labels")
    parser.add_argument(
        "--out", type=output_file(".toml"), required=True, help="output TOML (weights.toml)"
    )
    parser.add_argument(
        "--variant", choices=VARIANTS, default="full", help="energy variant (default full)"
    )
    parser.add_argument("--config", type=Path, help="TOML config (defaults: see `vehrecon config`)")
    parser.add_argument("--cnn-weights", help='CNN weights folder, "shipped" or "none"')
    parser.add_argument("--asm", help="shape model asset (overrides [shape].asm_path)")
    parser.add_argument(
        "--detector",
        choices=("labels", "stereo"),
        default="labels",
        help="stereo | labels (default: labels, the GT boxes)",
    )
    parser.add_argument("--frames", help="comma-separated frame ids (default: all)")
    parser.add_argument("--max-frames", type=int, help="the first N frames only")
    parser.add_argument("--rounds", type=int, default=2, help="rounds of hard negatives (2)")
    parser.add_argument(
        "--per-kind", type=int, default=12, help="wrong states drawn per kind and vehicle (12)"
    )
    parser.add_argument("--bootstrap", type=int, default=200, help="bootstrap resamples (200)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the draws and the sampler")
    parser.add_argument(
        "--min-position-m",
        type=float,
        default=MIN_POSITION_M,
        help=f"a state this far from the truth is wrong (default {MIN_POSITION_M})",
    )
    parser.add_argument(
        "--min-heading-deg",
        type=float,
        default=MIN_HEADING_DEG,
        help=f"... or this far in heading (default {MIN_HEADING_DEG})",
    )
    parser.add_argument(
        "--held-out",
        type=Path,
        help="split.json of experiments/cad_split.py: refuse scenes with a held-out CAD model",
    )
    parser.add_argument(
        "--candidates",
        type=_alphas,
        default=(0.5, 1.0),
        help="steps alpha in (0, 1] from the config's weights towards the fitted ones, each "
        "run by the sampler on the scenes; the best qualifying one (or the config's own "
        "weights) is written (default 0.5,1)",
    )
    parser.add_argument(
        "--max-loss-points",
        type=float,
        default=2.0,
        help="a candidate may lose at most this many points of t75 and theta5 on the scenes "
        "against the config's weights (default 2)",
    )
    parser.add_argument(
        "--select-by",
        choices=tuple(SELECT_BY),
        default="t75_theta5",
        help="what the step is chosen for (default t75_theta5: highest t75+theta5; "
        "median_position: lowest median position error)",
    )
    parser.add_argument("--resume", action="store_true", help="keep the cached frames")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.set_defaults(run=run)


def _alphas(text: str) -> tuple[float, ...]:
    try:
        values = tuple(float(v) for v in text.split(",") if v.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected comma-separated numbers, got {text!r}"
        ) from None
    if not values or any(not 0 < v <= 1 for v in values):
        raise argparse.ArgumentTypeError(f"every alpha must lie in (0, 1], got {text!r}")
    return values


def resolve_config(args: argparse.Namespace):
    from vehrecon_jax.config import load_config

    overrides: dict = {"energy": {"variant": args.variant}, "detect": {"source": args.detector}}
    if args.cnn_weights is not None:
        overrides["cnn"] = {"weights": args.cnn_weights}
    if args.asm is not None:
        overrides["shape"] = {"asm_path": args.asm}
    overrides["seed"] = args.seed
    return load_config(args.config, overrides)


def run(args: argparse.Namespace) -> int:
    from vehrecon_jax.data.kitti import KittiDataset

    settings = LearningSettings(
        variant=args.variant,
        detector=args.detector,
        rounds=args.rounds,
        per_kind=args.per_kind,
        bootstrap=args.bootstrap,
        seed=args.seed,
        min_position_m=args.min_position_m,
        min_heading_deg=args.min_heading_deg,
        candidates=tuple(args.candidates),
        max_loss_points=args.max_loss_points,
        select_by=args.select_by,
        resume=args.resume,
        progress=not args.no_progress,
    )
    if sys.argv[1:2] == ["learn-weights"]:
        command = shlex.join(["vehrecon", "learn-weights", *sys.argv[2:]])
    else:  # called from Python (cli.main(argv)): the parsed arguments instead
        parsed = {k: str(v) for k, v in vars(args).items() if not callable(v)}
        command = f"vehrecon learn-weights (from Python) {json.dumps(parsed, sort_keys=True)}"
    if args.held_out is not None:
        check_split(args.root, args.held_out)
    config = resolve_config(args)
    dataset = KittiDataset(args.root)
    ids = args.frames.split(",") if args.frames else dataset.frame_ids()
    ids = ids[: args.max_frames] if args.max_frames else ids
    frames = [f for f in dataset.frames(ids) if f.has_labels]
    cache = args.out.with_name(args.out.name + ".cache")
    names, selected, report = learn_term_weights(
        config, frames, args.root, settings, cache, command
    )
    report_path = write_outputs(args.out, names, selected, report, command)
    bootstrap = report["bootstrap"]
    print(f"learned weights ({report['vehicles']} vehicles, {report['seconds']:.0f} s):")
    print(f"  {'':14s} {'weight':>15s} {'typical gap':>12s} {'x weight':>9s}")
    for name in names:
        b = bootstrap.get(name, {})
        spread = f" +- {b['std']:.3f}" if b else ""
        weighted = report["typical_weighted_gap"]["learned"][name]
        print(
            f"  {weight_field(name):14s} {report['weights'][name]:7.3f}{spread:8s} "
            f"{report['typical_gap'][name]:12.4g} {weighted:9.4g}"
        )
    wins = report["truth_beats_all_wrong"]
    print(
        f"truth below every wrong state: paper {100 * wins['paper']:.1f} %, "
        f"learned {100 * wins['learned']:.1f} %"
    )
    print(f"wrote {args.out}, {report_path}, {args.out.with_suffix('.png')}")
    return 0
