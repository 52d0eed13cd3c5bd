"""``vehrecon learn-asm``: learn the subcategory-aware ASM from CAD meshes or from the templates.

With ``--cad DIR...`` every ApolloCar3D JSON / Gazebo model found under the folders is
annotated automatically by registering the type's template (:mod:`vehrecon_jax.shape.annotate`)
and the ASM is learned from the registered keypoints. Without ``--cad`` the procedural template
set (:mod:`vehrecon_jax.shape.templates`) is the exemplar set (the shipped default asset).
Writes FILE, ``FILE.report.json`` and, with ``--figures DIR``, the ASM-modes and RMSE figures.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import time
from pathlib import Path

from vehrecon_jax.commands import SUMMARIES, output_file
from vehrecon_jax.data.atomic import atomic_write_text
from vehrecon_jax.errors import InputError

LOG = logging.getLogger(__name__)


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "learn-asm",
        help=SUMMARIES["learn-asm"],
        description=__doc__.split("\n\n", 1)[1],
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument(
        "--cad",
        type=Path,
        nargs="+",
        action="extend",
        metavar="DIR",
        help="folders with ApolloCar3D *.json and/or Gazebo model folders",
    )
    parser.add_argument(
        "--out",
        type=output_file(".npz"),
        required=True,
        metavar="FILE",
        help="asset to write (npz); the report goes to FILE.report.json",
    )
    parser.add_argument(
        "--save-registrations",
        type=Path,
        metavar="DIR",
        help="write each registered template mesh (PLY, frame V) here",
    )
    parser.add_argument(
        "--figures",
        type=Path,
        metavar="DIR",
        help="write <stem>_modes.png and <stem>_rmse.png here",
    )
    parser.add_argument(
        "--max-components",
        type=int,
        default=10,
        help="components kept in the asset (default 10; templates: all)",
    )
    parser.add_argument(
        "--steps",
        type=int,
        default=None,
        help="optimiser steps of each registration stage (default 150 and 150)",
    )
    parser.add_argument(
        "--limit", type=int, default=None, help="use only the first N CAD models (quick checks)"
    )
    parser.add_argument("--seed", type=int, default=0, help="template set seed (no --cad)")
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from vehrecon_jax.shape import learn

    start = time.perf_counter()
    command = "vehrecon learn-asm " + " ".join(sys.argv[2:]) if len(sys.argv) > 2 else ""
    if args.max_components < 1:
        raise InputError("--max-components", "must be >= 1")
    if args.limit is not None and args.limit < 3:
        # PCA needs two exemplars, and the held-out RMSE of the report leaves one out
        raise InputError("--limit", f"needs at least 3 CAD models, got {args.limit}")
    if args.cad:
        for folder in args.cad:
            if not folder.is_dir():
                raise InputError(folder, "CAD folder not found")
        result = learn.learn_from_cad(
            args.cad,
            steps=args.steps,
            limit=args.limit,
            registrations_dir=args.save_registrations,
            command=command,
            max_components=args.max_components,
        )
    else:
        result = learn.learn_from_templates(seed=args.seed, command=command)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    from vehrecon_jax.shape.asset import save_asset

    save_asset(args.out, result.arrays)
    report = dict(result.report)
    report["seconds"] = round(time.perf_counter() - start, 1)
    atomic_write_text(
        Path(str(args.out) + ".report.json"), json.dumps(report, indent=2, sort_keys=True) + "\n"
    )
    if args.figures:
        args.figures.mkdir(parents=True, exist_ok=True)
        learn.write_figures(result, args.figures, args.out.stem)
    print(
        f"{args.out}: {report['n_exemplars']} exemplars, {report['n_keypoints']} keypoints, "
        f"types {report['types']}, held-out RMSE {report['heldout_keypoint_rmse_m']}, "
        f"{report['seconds']} s"
    )
    return 0
