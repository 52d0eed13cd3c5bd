"""One module per ``vehrecon`` subcommand, each with ``register(subparsers)``.

This module is imported to build ``vehrecon --help`` and must stay free of heavy imports: it holds
only the table of subcommands (CLI name -> module, one-line summary), which ``cli.py`` uses to
list every command without importing any, and which each command's ``register`` reads for its
``help=`` line so that the summary is written once.
"""

from __future__ import annotations

#: CLI name -> module under ``vehrecon_jax.commands``, in the order ``--help`` lists them
#: (roughly the data flow).
MODULES = {
    "info": "info",
    "config": "config",
    "disparity": "disparity",
    "detect": "detect",
    "learn-asm": "learn_asm",
    "synth": "synth",
    "scene-crops": "scene_crops",
    "train-cnn": "train_cnn",
    "eval-cnn": "eval_cnn",
    "reconstruct": "reconstruct",
    "learn-weights": "learn_weights",
    "evaluate": "evaluate",
    "bench": "bench",
    "demo": "demo",
}

#: CLI name -> the one line ``vehrecon --help`` shows for it.
SUMMARIES = {
    "info": "summarise a KITTI-layout root or a calibration file",
    "config": "print the default config or validate a TOML config",
    "disparity": "compute the disparity of a rectified stereo pair (KITTI 16-bit PNG)",
    "detect": "detect vehicles (boxes + masks) in a stereo frame",
    "learn-asm": "learn the shape model (ASM) from CAD meshes or the procedural templates",
    "synth": "render stereo frames with ground truth in the KITTI object layout",
    "scene-crops": "render CNN training crops from street scenes of CAD meshes (KITTI-style boxes)",
    "train-cnn": "train the multi-branch CNN on rendered crops",
    "eval-cnn": "validation figures of CNN weights on rendered held-out crops",
    "reconstruct": "reconstruct the vehicles of every frame of a KITTI-layout root",
    "learn-weights": "learn the relative weights of the energy terms on rendered scenes",
    "evaluate": "score KITTI-format predictions against reference labels",
    "bench": "benchmark the energies and the sampler (particles/s, s per vehicle)",
    "demo": "render a few stereo frames, reconstruct their vehicles, evaluate, draw",
}


def add_template_parts_argument(parser) -> None:
    """``--template-parts`` (:data:`vehrecon_jax.synth.TEMPLATE_PARTS`) for the commands that
    render template vehicles."""
    from vehrecon_jax.synth import TEMPLATE_PARTS

    parser.add_argument(
        "--template-parts",
        choices=TEMPLATE_PARTS,
        default=TEMPLATE_PARTS[0],
        help="geometric (default): template vehicles' glass and lights by the CAD meshes' "
        "geometric rules, which miss panes and lights on some exemplars (what the shipped CNN "
        "was trained on); topology: from the shape topology, every template with windscreen, "
        "rear window and lights (docs/results.md, Part 0n)",
    )


def add_light_layout_argument(parser) -> None:
    """``--light-layout`` (:attr:`vehrecon_jax.synth.frame.SynthConfig.light_layout`) for the
    commands that render scenes."""
    from vehrecon_jax.synth import LIGHT_LAYOUTS

    parser.add_argument(
        "--light-layout",
        choices=LIGHT_LAYOUTS,
        default=LIGHT_LAYOUTS[0],
        help="one_colour (default): all of a vehicle's lights one colour, clear or red, the "
        "renderer of every table and of the shipped CNN's crops; front_rear: clear head "
        "lights, red tail lights, as on real cars (same scenes otherwise; docs/results.md "
        "Part 0k)",
    )


def output_file(*suffixes: str):
    """An argparse ``type=`` for an output file that must end with one of ``suffixes``
    (case-insensitive): a wrong suffix is a usage error, not a file of one format under
    another's name (``disparity --out d.jpg`` writing a 16-bit PNG)."""
    from pathlib import Path

    def parse(text: str) -> Path:
        path = Path(text)
        if path.suffix.lower() not in suffixes:
            import argparse

            raise argparse.ArgumentTypeError(
                f"{text}: the file must end with {' or '.join(suffixes)}"
            )
        return path

    parse.__name__ = "output file"
    return parse
