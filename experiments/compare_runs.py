"""One compact Markdown table from several ablation outputs (``experiments/ablation.py --out``).

Each ``--run LABEL=OUT`` names an ablation output folder; its ``evaluation/<variant>.json`` files
(written by the ablation) give one row per difficulty, run and variant, in the order of the
runs and then of ``--variants``. ``--bold`` marks the best value of each column within each
difficulty (highest for percentages, lowest for medians and MADs; ``n`` and ``recall`` are not
marked: they count matched cars, not accuracy). Nothing is recomputed: the values are the
ablation's own, rounded as in its tables.

    python experiments/compare_runs.py --run "paper schedule=/tmp/b/gt_cnn" \\
        --run "long schedule=/tmp/b/gt_cnn_long" --variants full,full_refine --bold
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from ablation import VARIANT_TITLES, _fmt, _markdown  # noqa: E402

from vehrecon_jax.config import VARIANTS  # noqa: E402
from vehrecon_jax.eval.difficulty import DIFFICULTIES  # noqa: E402

#: (key, title, digits, "max" | "min" | None: which value is best).
COLUMNS = (
    ("n", "n", 0, None),
    ("recall", "recall %", 1, None),
    ("t25", "t25 %", 1, "max"),
    ("t75", "t75 %", 1, "max"),
    ("theta5", "θ5 %", 1, "max"),
    ("theta22_5", "θ22.5 %", 1, "max"),
    ("t75_theta5", "t75+θ5 %", 1, "max"),
    ("median_t_m", "med t [m]", 2, "min"),
    ("median_theta_deg", "med θ [°]", 1, "min"),
    ("type_top1", "type top-1 %", 1, "max"),
)


def parse_run(text: str) -> tuple[str, Path]:
    label, sep, folder = text.partition("=")
    if not sep or not label or not folder:
        raise argparse.ArgumentTypeError(f"--run wants LABEL=OUT, got {text!r}")
    return label, Path(folder)


def load_runs(runs, variants) -> list[tuple[str, str, dict]]:
    """(run label, variant, evaluation) for every run and variant that was evaluated."""
    rows = []
    for label, folder in runs:
        evaluation = folder / "evaluation"
        if not evaluation.is_dir():
            raise SystemExit(f"{folder}: no evaluation/ folder (not an ablation output?)")
        found = [v for v in variants if (evaluation / f"{v}.json").is_file()]
        if not found:
            raise SystemExit(f"{evaluation}: none of the variants {', '.join(variants)}")
        for variant in found:
            rows.append((label, variant, json.loads((evaluation / f"{variant}.json").read_text())))
    return rows


def compare_table(rows, columns=COLUMNS, bold: bool = False) -> str:
    header = ["difficulty", "run", "variant", *[title for _, title, _, _ in columns]]
    body = []
    for difficulty in DIFFICULTIES:
        level = [[results[difficulty].get(key) for key, *_ in columns] for *_, results in rows]
        cells = [
            [_fmt(v, digits) for v, (_, _, digits, _) in zip(values, columns, strict=True)]
            for values in level
        ]
        if bold and len(rows) > 1:
            for j, (*_, best) in enumerate(columns):
                shown = [(float(c[j]), i) for i, c in enumerate(cells) if c[j] != "-"]
                if best is None or not shown:
                    continue
                target = (max if best == "max" else min)(v for v, _ in shown)
                for value, i in shown:
                    if value == target:
                        cells[i][j] = f"**{cells[i][j]}**"
        for (label, variant, _), row in zip(rows, cells, strict=True):
            body.append([difficulty, label, VARIANT_TITLES[variant], *row])
    return _markdown(header, body)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--run", type=parse_run, action="append", required=True, metavar="LABEL=OUT"
    )
    parser.add_argument("--variants", default=",".join(VARIANTS))
    parser.add_argument("--bold", action="store_true", help="mark the best value per difficulty")
    args = parser.parse_args(argv)
    variants = [v for v in args.variants.split(",") if v]
    unknown = sorted(set(variants) - set(VARIANTS))
    if unknown:
        parser.error(f"unknown variants {unknown}; choose from {', '.join(VARIANTS)}")
    print(compare_table(load_runs(args.run, variants), bold=args.bold))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
