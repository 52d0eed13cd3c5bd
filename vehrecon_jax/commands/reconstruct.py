"""``vehrecon reconstruct``: the method over the frames of a KITTI-layout root.

Writes, per frame, ``OUT/label_2/<id>.txt`` (KITTI label_2 rows with score),
``OUT/json/<id>.json`` (full state, type distribution, energy per term, timings, seed and
settings fingerprint), ``OUT/vehicles/<id>.json``, ``OUT/mesh/<id>_<row>.ply`` (and pictures with
``--pictures``), each atomically, and last ``OUT/manifest/<id>.json`` listing them with their
hashes (:mod:`vehrecon_jax.runs.manifest`): a frame is done only when its manifest checks out, so
``--resume`` after a kill at any moment redoes exactly the unfinished frames. ``OUT/run.json``
holds the run's settings fingerprint (:mod:`vehrecon_jax.runs.fingerprint`: config, seed, shape
model, CNN weights, code version); ``--resume`` with other settings refuses
(``--allow-settings-change`` overrides: frames of the old settings are then redone). A frame that
fails (unreadable image, bad calib, ...) is logged with its file and the problem, its outputs are
removed, it is recorded in ``OUT/failures.json``, and the run goes on; the exit status is then 3
(0: every frame done, 2: usage or input error). Each frame's PRNG key is derived from the seed
and the frame id, so results do not depend on which frames run, in which order, on which worker,
or whether the run was resumed.

``--workers N`` spreads the frames over a local Dask cluster of N worker processes and
``--scheduler ADDRESS`` over an existing Dask cluster (:mod:`vehrecon_jax.distributed`); the
outputs are the serial run's, and each worker process compiles once.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
from pathlib import Path

from tqdm import tqdm

from vehrecon_jax.commands import SUMMARIES
from vehrecon_jax.config import (
    VARIANTS,
    Config,
    dumps_toml,
    energy_weights_overrides,
    load_config,
)
from vehrecon_jax.data.atomic import atomic_write_text
from vehrecon_jax.data.kitti import KittiDataset
from vehrecon_jax.errors import InputError
from vehrecon_jax.runs.frames import (
    reconstruct_frame_task,
)

log = logging.getLogger(__name__)


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "reconstruct",
        help=SUMMARIES["reconstruct"],
        description="Fit the shape model to every detected vehicle of each frame and write KITTI "
        "label_2 files and JSON states. Frame ids are the stems of image_2/*.png. A frame is "
        "done when OUT/manifest/<id>.json (written last) lists its files; --resume redoes the "
        "others. Exit status: 0 every frame done, 3 some frames failed (OUT/failures.json), "
        "2 usage or input error.",
    )
    parser.add_argument("--root", type=Path, required=True, help="KITTI root (DIR or DIR/training)")
    parser.add_argument("--out", type=Path, required=True, help="output folder")
    parser.add_argument("--frames", help="comma-separated frame ids (default: all)")
    parser.add_argument("--variant", choices=VARIANTS, help="energy variant (default: config's)")
    parser.add_argument(
        "--detector",
        help="stereo | labels | FILE or DIR of detection files (DIR/<id>.json); default: config's",
    )
    parser.add_argument("--config", type=Path, help="TOML config (defaults: the paper's values)")
    parser.add_argument(
        "--cnn-weights",
        help='CNN weights folder, "shipped" (the package\'s) or "none" (overrides [cnn].weights)',
    )
    parser.add_argument("--asm", help="shape model asset (overrides [shape].asm_path)")
    parser.add_argument(
        "--energy-weights",
        type=Path,
        help="TOML of [energy] w_* weights (e.g. experiments/configs/learned_weights.toml, the "
        "output of `vehrecon learn-weights`) over the config's",
    )
    parser.add_argument("--seed", type=int, help="PRNG seed (overrides the config's)")
    parser.add_argument(
        "--resume",
        action="store_true",
        help="skip frames whose manifest checks out (same settings, every file present and "
        "unchanged); refuses when OUT was made with other settings",
    )
    parser.add_argument(
        "--allow-settings-change",
        action="store_true",
        help="with --resume, go on although OUT was made with other settings (the frames made "
        "with them are redone)",
    )
    parser.add_argument("--pictures", action="store_true", help="also write overlays (PNG)")
    where = parser.add_mutually_exclusive_group()
    where.add_argument(
        "--workers",
        type=int,
        metavar="N",
        help="run the frames on a local Dask cluster of N worker processes (default: serial, "
        "in this process)",
    )
    where.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="run the frames on the Dask cluster of this scheduler (e.g. tcp://host:8786); "
        "ROOT, OUT and the config's paths must be the same files on every worker",
    )
    parser.set_defaults(run=run)


def resolve_config(args: argparse.Namespace) -> Config:
    overrides: dict = {}
    if args.variant:
        overrides.setdefault("energy", {})["variant"] = args.variant  # Config adds its refine
    if args.detector:
        overrides.setdefault("detect", {})["source"] = args.detector
    if args.cnn_weights is not None:
        overrides.setdefault("cnn", {})["weights"] = args.cnn_weights
    if args.asm is not None:
        overrides.setdefault("shape", {})["asm_path"] = args.asm
    if args.seed is not None:
        overrides["seed"] = args.seed
    if getattr(args, "energy_weights", None) is not None:
        overrides.setdefault("energy", {}).update(
            energy_weights_overrides(args.energy_weights)["energy"]
        )
    return load_config(args.config, overrides)


def _frame_results(args: argparse.Namespace, config: Config, dataset: KittiDataset, todo):
    """Yields each frame's task result: serially here, or from Dask workers."""
    if args.workers is None and args.scheduler is None:
        for frame_id in todo:
            yield reconstruct_frame_task(dataset.root, frame_id, config, args.out, args.pictures)
        return
    from vehrecon_jax.distributed import dask_client, reconstruct_frames_distributed

    if args.workers is not None and args.workers < 1:
        raise InputError("--workers", f"must be at least 1, got {args.workers}")
    if not logging.getLogger("vehrecon_jax").isEnabledFor(logging.DEBUG):
        # the in-process scheduler's connection chatter, unless -v
        logging.getLogger("distributed").setLevel(logging.WARNING)
    frames_of_worker: dict[int, list[str]] = {}
    reconstructors_of_worker: dict[int, int] = {}
    with dask_client(args.workers, args.scheduler) as client:
        for result in reconstruct_frames_distributed(
            client, dataset.root, todo, config, args.out, args.pictures
        ):
            if result["ok"]:
                frames_of_worker.setdefault(result["pid"], []).append(result["frame"])
                reconstructors_of_worker[result["pid"]] = result["reconstructors"]
            yield result
    for pid, frames in sorted(frames_of_worker.items()):
        log.info(
            "worker process %d: %d frames (%s), %d Reconstructor(s) built",
            pid,
            len(frames),
            ",".join(sorted(frames)),
            reconstructors_of_worker[pid],
        )


def run(args: argparse.Namespace) -> int:
    from vehrecon_jax.runs import EXIT_FRAMES_FAILED, EXIT_OK
    from vehrecon_jax.runs.manifest import frame_done, frame_ids_option

    if args.workers is not None and args.workers < 1:
        raise InputError("--workers", f"must be at least 1, got {args.workers}")
    if args.allow_settings_change and not args.resume:
        raise InputError("--allow-settings-change", "only applies with --resume")
    config = resolve_config(args)
    dataset = KittiDataset(args.root)
    ids = frame_ids_option(args.frames) or dataset.frame_ids()
    if not ids:
        raise InputError(dataset.root, "no frames (image_2/*.png) to reconstruct")
    out: Path = args.out
    if out.exists() and not out.is_dir():
        raise InputError(out, "--out names an existing file; it must be a folder")
    out.mkdir(parents=True, exist_ok=True)
    fingerprint = _record_settings(out, config, args)
    todo = [i for i in ids if not (args.resume and frame_done(out, i, fingerprint)[0])]
    if len(todo) < len(ids):
        log.info("resuming: %d of %d frames already done", len(ids) - len(todo), len(ids))
    failures_path = out / "failures.json"
    recorded = {}
    if failures_path.is_file():
        try:
            recorded = json.loads(failures_path.read_text())
        except ValueError:
            recorded = {}
    # failures.json is the truth for the folder: a frame done (now or before) has no entry
    recorded = {k: v for k, v in recorded.items() if k not in ids or k in todo}

    def save_failures():
        atomic_write_text(failures_path, json.dumps(recorded, indent=2, sort_keys=True) + "\n")

    save_failures()
    failures, done, vehicles, seconds = {}, 0, 0, 0.0
    results = _frame_results(args, config, dataset, todo)
    for result in tqdm(results, total=len(todo), desc="frames", unit="frame", disable=None):
        if not result["ok"]:
            failures[result["frame"]] = result["problem"]
            recorded[result["frame"]] = result["problem"]
        else:
            done += 1
            vehicles += result["vehicles"]
            seconds += result["seconds"]
            recorded.pop(result["frame"], None)
        save_failures()
    failures = {frame_id: failures[frame_id] for frame_id in todo if frame_id in failures}
    print(
        f"{done} frames reconstructed ({vehicles} vehicles, {seconds:.1f} s), "
        f"{len(ids) - len(todo)} skipped as done, {len(failures)} failed -> {out}"
    )
    for frame_id, problem in failures.items():
        print(f"  failed {frame_id}: {problem}")
    if failures:
        print(
            f"exit status {EXIT_FRAMES_FAILED}: {len(failures)} of {len(ids)} frames failed "
            f"(listed in {failures_path})",
            file=sys.stderr,
        )
        return EXIT_FRAMES_FAILED
    return EXIT_OK


def _record_settings(out: Path, config: Config, args: argparse.Namespace) -> str:
    """Write OUT/config.toml and OUT/run.json (the settings fingerprint); with --resume, refuse
    a folder made with other settings unless --allow-settings-change. Returns the id."""
    from vehrecon_jax.runs.fingerprint import differences, fingerprint_id, run_fingerprint

    components = run_fingerprint(config)
    fingerprint = fingerprint_id(components)
    for name in ("config.toml", "run.json", "failures.json"):
        for stray in out.glob(f".{name}.*.tmp"):  # left by a killed run's atomic writes
            stray.unlink(missing_ok=True)
    run_path = out / "run.json"
    if run_path.is_file():
        try:
            previous = json.loads(run_path.read_text())
        except ValueError:
            previous = {}
        if previous.get("fingerprint") not in (None, fingerprint):
            changed = differences(previous.get("components", {}), components)
            detail = "; ".join(changed) or "fingerprint differs"
            if args.resume and not args.allow_settings_change:
                raise InputError(
                    out,
                    f"made with other settings ({detail}); resume with the same settings, "
                    "write to another --out, or add --allow-settings-change to redo its frames",
                )
            log.warning("%s was made with other settings (%s): its frames are redone", out, detail)
    header = f"# vehrecon run settings; fingerprint {fingerprint} (run.json lists what it covers)\n"
    atomic_write_text(out / "config.toml", header + dumps_toml(config))
    atomic_write_text(
        run_path,
        json.dumps({"fingerprint": fingerprint, "components": components}, indent=2) + "\n",
    )
    return fingerprint
