"""The documented split of the shared CAD meshes into a learning part and a held-out benchmark part.

Rule (deterministic, stratified by our vehicle type): the models of each type, sorted by model
id, are numbered 0, 1, 2, ...; every model whose number is 1 modulo 3 is held out for the
benchmark, the others are for learning (shape model, CNN). A type with a single model (the Gazebo
``pickup``, the only truck, and ``ambulance``, the only van) stays in the learning part, so the
shape model keeps every type and the benchmark's vehicles are cars (evaluate with
``--pose-types car``).

Writes ``OUT/learn/`` and ``OUT/benchmark/`` (copies of the chosen files, in the source layout, for
``vehrecon learn-asm --cad OUT/learn`` and ``vehrecon synth --cad OUT/benchmark``) and
``OUT/split.json`` (the model ids of each part). OUT must be outside the repository: the meshes
are licensed data and are never committed.

    python experiments/cad_split.py --cad ../shared/data/cad --out /tmp/cad_split
"""

from __future__ import annotations

import argparse
import json
import shutil
from collections import defaultdict
from pathlib import Path

from vehrecon_jax.data.atomic import atomic_write_text
from vehrecon_jax.shape.cad import list_cad_models

HELD_OUT_RESIDUE = 1  # number % 3 == 1 -> benchmark


def split_models(entries) -> dict[str, list]:
    """{"learn": [...], "benchmark": [...]} of CadEntry, by the rule in the module docstring."""
    by_type = defaultdict(list)
    for entry in sorted(entries, key=lambda e: e.model_id):
        by_type[entry.type_name].append(entry)
    parts = {"learn": [], "benchmark": []}
    for models in by_type.values():
        for number, entry in enumerate(models):
            held_out = len(models) > 1 and number % 3 == HELD_OUT_RESIDUE
            parts["benchmark" if held_out else "learn"].append(entry)
    return parts


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--cad", type=Path, nargs="+", required=True, help="CAD folders")
    parser.add_argument("--out", type=Path, required=True, help="output folder (outside the repo)")
    args = parser.parse_args(argv)
    repo = Path(__file__).resolve().parents[1]
    if args.out.resolve().is_relative_to(repo):
        parser.error(f"{args.out} is inside the repository; the meshes must not land there")
    parts = split_models(list_cad_models(args.cad))
    record = {}
    for part, entries in parts.items():
        for entry in entries:
            target = args.out / part / entry.source / entry.path.name
            target.parent.mkdir(parents=True, exist_ok=True)
            if entry.path.is_dir():
                shutil.copytree(entry.path, target, dirs_exist_ok=True)
            else:
                shutil.copy2(entry.path, target)
        record[part] = [{"model": e.model_id, "type": e.type_name} for e in entries]
        types = sorted({e.type_name for e in entries})
        print(f"{part}: {len(entries)} models ({', '.join(types)}) -> {args.out / part}")
    atomic_write_text(args.out / "split.json", json.dumps(record, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
