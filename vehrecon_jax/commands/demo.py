"""``vehrecon demo``: the whole method on the embedded default (rendered template vehicles)."""

from __future__ import annotations

import argparse
from pathlib import Path

from vehrecon_jax.commands import (
    SUMMARIES,
    add_light_layout_argument,
    add_template_parts_argument,
)


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "demo",
        help=SUMMARIES["demo"],
        description="Renders KITTI-like stereo frames of procedurally generated vehicles (nothing "
        "from ../shared), runs stereo matching, ground plane, free space, the stereo detector and "
        "the SMC sampler, evaluates against the rendered ground truth and writes pictures.",
    )
    parser.add_argument("--out", type=Path, default=Path("demo_out"), help="output folder")
    parser.add_argument("--frames", type=int, default=3, help="frames to render (default 3)")
    parser.add_argument("--seed", type=int, default=0, help="scene seed (default 0)")
    parser.add_argument(
        "--config",
        type=Path,
        help="TOML config (default: the package default, Full+refine with the shipped CNN)",
    )
    add_light_layout_argument(parser)
    add_template_parts_argument(parser)
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from vehrecon_jax.config import load_config
    from vehrecon_jax.demo import run_demo

    config = load_config(args.config) if args.config else None
    run_demo(
        args.out,
        frames=args.frames,
        seed=args.seed,
        config=config,
        light_layout=args.light_layout,
        template_parts=args.template_parts,
    )
    return 0
