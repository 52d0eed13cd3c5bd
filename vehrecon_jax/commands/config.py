"""``vehrecon config``: print the defaults, or validate a config file and print it resolved."""

from __future__ import annotations

import argparse
from pathlib import Path

from vehrecon_jax.commands import SUMMARIES
from vehrecon_jax.config import dumps_toml, load_config
from vehrecon_jax.config_comments import dumps_commented_toml


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "config",
        help=SUMMARIES["config"],
        description="Without FILE, print every parameter as TOML with its meaning (unit where it "
        "has one) and its default (the paper's values where the paper gives one). With FILE, "
        "validate it and print the resolved config the same way, changed values marked; a bad "
        "key is named.",
    )
    parser.add_argument("file", nargs="?", type=Path, help="a TOML config to validate")
    parser.add_argument("--plain", action="store_true", help="bare key = value lines, no comments")
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    config = load_config(args.file)
    print(dumps_toml(config) if args.plain else dumps_commented_toml(config), end="")
    return 0
