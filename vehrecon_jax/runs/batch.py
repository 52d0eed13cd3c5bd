"""A batch run over the frames of a KITTI-layout root (``vehrecon reconstruct``): the settings
recorded and checked, the frames still to do, each frame's task run here or on Dask workers, the
failures kept in ``OUT/failures.json``.

``OUT/run.json`` holds the run's settings fingerprint (:mod:`vehrecon_jax.runs.fingerprint`) and
``OUT/config.toml`` the whole config; with ``resume`` the frames whose manifest checks out under
the same fingerprint are skipped (:func:`vehrecon_jax.runs.manifest.frame_done`), and a folder
made with other settings is refused unless ``allow_settings_change`` (its frames are then
redone). ``OUT/failures.json`` is rewritten after every frame, so it is the truth for the folder
at any moment: a frame done (now or before) has no entry.
"""

from __future__ import annotations

import dataclasses
import json
import logging
from collections.abc import Iterator, Sequence
from pathlib import Path

from tqdm import tqdm

from vehrecon_jax.config import Config, dumps_toml
from vehrecon_jax.data.atomic import atomic_write_text
from vehrecon_jax.data.kitti import KittiDataset
from vehrecon_jax.errors import InputError
from vehrecon_jax.runs.frames import reconstruct_frame_task

log = logging.getLogger(__name__)


@dataclasses.dataclass
class BatchSummary:
    """What a batch run did.

    Attributes:
      frames: the frame ids of the run (done before or now, or failed).
      done: frames reconstructed now; skipped: frames already done (``resume``).
      vehicles, seconds: vehicles reconstructed now and the frames' seconds, summed.
      failures: frame id -> problem, for the frames that failed now.
      failures_path: ``OUT/failures.json``.
    """

    frames: list[str]
    done: int
    skipped: int
    vehicles: int
    seconds: float
    failures: dict[str, str]
    failures_path: Path


def recorded_root(out: Path) -> str | None:
    """The dataset root ``OUT/run.json`` says the folder was made from (None if unknown)."""
    try:
        return json.loads((out / "run.json").read_text()).get("root")
    except (OSError, ValueError, AttributeError):
        return None


def record_settings(
    out: Path,
    config: Config,
    resume: bool = False,
    allow_settings_change: bool = False,
    root: str | None = None,
) -> str:
    """Writes ``OUT/config.toml`` and ``OUT/run.json`` (the settings fingerprint, and the
    dataset ``root`` when given); with ``resume``, refuses a folder made with other settings
    unless ``allow_settings_change``. Returns the fingerprint's id."""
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
            if resume and not allow_settings_change:
                raise InputError(
                    out,
                    f"made with other settings ({detail}); resume with the same settings, "
                    "write to another --out, or add --allow-settings-change to redo its frames",
                )
            log.warning(
                "%s was made with other settings (%s): the frames of this run are redone",
                out,
                detail,
            )
    header = f"# vehrecon run settings; fingerprint {fingerprint} (run.json lists what it covers)\n"
    atomic_write_text(out / "config.toml", header + dumps_toml(config))
    record = {"fingerprint": fingerprint, "components": components}
    if root is not None:
        record["root"] = root
    atomic_write_text(run_path, json.dumps(record, indent=2) + "\n")
    return fingerprint


def frame_results(
    root: Path,
    todo: Sequence[str],
    config: Config,
    out: Path,
    pictures: bool = False,
    workers: int | None = None,
    scheduler: str | None = None,
) -> Iterator[dict]:
    """Yields each frame's task result (:func:`~vehrecon_jax.runs.frames.reconstruct_frame_task`):
    serially here, or from Dask workers (``workers`` local processes, or the cluster at
    ``scheduler``; :mod:`vehrecon_jax.distributed`)."""
    if workers is None and scheduler is None:
        for frame_id in todo:
            yield reconstruct_frame_task(root, frame_id, config, out, pictures)
        return
    from vehrecon_jax.distributed import dask_client, reconstruct_frames_distributed

    if workers is not None and workers < 1:
        raise InputError("--workers", f"must be at least 1, got {workers}")
    if not logging.getLogger("vehrecon_jax").isEnabledFor(logging.DEBUG):
        # the in-process scheduler's connection chatter, unless -v
        logging.getLogger("distributed").setLevel(logging.WARNING)
    frames_of_worker: dict[int, list[str]] = {}
    reconstructors_of_worker: dict[int, int] = {}
    with dask_client(workers, scheduler) as client:
        for result in reconstruct_frames_distributed(client, root, todo, config, out, pictures):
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


def reconstruct_dataset(
    root: Path,
    out: Path,
    config: Config,
    frame_ids: Sequence[str] | None = None,
    resume: bool = False,
    allow_settings_change: bool = False,
    pictures: bool = False,
    workers: int | None = None,
    scheduler: str | None = None,
) -> BatchSummary:
    """Reconstructs the frames of ``root`` (``frame_ids``, default all) into ``out``.

    Raises:
      InputError: no frames, ``out`` a file, bad ``workers``, ``allow_settings_change`` without
        ``resume``, or (with ``resume``) a folder made with other settings.
    """
    from vehrecon_jax.runs.manifest import check_frame_id, frame_done, frames_of_other_settings

    if workers is not None and workers < 1:
        raise InputError("--workers", f"must be at least 1, got {workers}")
    if allow_settings_change and not resume:
        raise InputError("--allow-settings-change", "only applies with --resume")
    dataset = KittiDataset(root)
    ids = list(frame_ids or dataset.frame_ids())
    if not ids:
        raise InputError(dataset.root, "no frames (image_2/*.png) to reconstruct")
    # an id that cannot name output files (a stray "000001 (copy).png") is that frame's failure,
    # recorded like any other, not the whole run's
    unusable = {}
    for frame_id in ids:
        try:
            check_frame_id(frame_id)
        except ValueError as exc:
            unusable[frame_id] = f"{dataset.root / 'image_2' / frame_id}.png: {exc}"
            log.error("frame %s skipped: %s", frame_id, exc)
    ids = [i for i in ids if i not in unusable]
    if out.exists() and not out.is_dir():
        raise InputError(out, "--out names an existing file; it must be a folder")
    out.mkdir(parents=True, exist_ok=True)
    # the frames' outputs are of one root: resuming from another would keep frames of it
    root_text, redo = str(dataset.root.resolve()), False
    before = recorded_root(out) if resume else None
    if before not in (None, root_text):
        if not allow_settings_change:
            raise InputError(
                out,
                f"made from another --root ({before}, now {root_text}); resume from the same "
                "root, write to another --out, or add --allow-settings-change to redo its frames",
            )
        log.warning("%s was made from %s: its frames are redone", out, before)
        redo = True
    fingerprint = record_settings(out, config, resume, allow_settings_change, root_text)
    todo = []
    for frame_id in ids:
        done, why = (
            (False, "") if redo or not resume else frame_done(out, frame_id, fingerprint, pictures)
        )
        if not done:
            todo.append(frame_id)
            if why.startswith("input "):
                log.warning("frame %s is redone: %s since it was made", frame_id, why)
    if len(todo) < len(ids):
        log.info("resuming: %d of %d frames already done", len(ids) - len(todo), len(ids))
    # frames of the folder this run does not touch keep what made them: say so, since run.json
    # now names this run's settings and `vehrecon evaluate` reads every label file
    in_run = set(ids)
    untouched = [f for f in frames_of_other_settings(out, fingerprint) if f not in in_run]
    if untouched:
        shown = ", ".join(untouched[:5]) + (", ..." if len(untouched) > 5 else "")
        log.warning(
            "%s: %d frame(s) outside this run were made with other settings and keep their "
            "outputs (%s); OUT/manifest/<id>.json records each frame's fingerprint",
            out,
            len(untouched),
            shown,
        )
    failures_path = out / "failures.json"
    recorded = {}
    if failures_path.is_file():
        try:
            recorded = json.loads(failures_path.read_text())
        except ValueError:
            recorded = {}
    # failures.json is the truth for the folder: a frame done (now or before) has no entry
    recorded = {k: v for k, v in recorded.items() if k not in ids or k in todo}
    recorded.update(unusable)

    def save_failures():
        atomic_write_text(failures_path, json.dumps(recorded, indent=2, sort_keys=True) + "\n")

    save_failures()
    failures, done, vehicles, seconds = dict(unusable), 0, 0, 0.0
    results = frame_results(dataset.root, todo, config, out, pictures, workers, scheduler)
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
    failures = {
        frame_id: failures[frame_id] for frame_id in [*unusable, *todo] if frame_id in failures
    }
    return BatchSummary(
        [*unusable, *ids], done, len(ids) - len(todo), vehicles, seconds, failures, failures_path
    )
