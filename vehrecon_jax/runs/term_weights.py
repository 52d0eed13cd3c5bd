"""The relative weights of the energy terms, learned on rendered scenes (``learn-weights``).

Per round: every frame of ``--root`` is reconstructed with the current weights (the sampler's
estimates are the hard negatives); each estimate matched to a ground-truth label (IoU >= 0.5)
gives the vehicle's true state (the label's pose in the frame's ground frame, the estimate's
shape coefficients), and :func:`vehrecon_jax.inference.wrong_states.draw_wrong_states` draws wrong
states around it. The unweighted terms of the truth and of every wrong state come from one
vmapped pass per frame. Then :func:`vehrecon_jax.energy.weight_learning.fit_weights` learns the
weights on all rounds' vehicles so far, and the next round runs the sampler with them.

Outputs, beside ``--out`` (a TOML config with the learned ``[energy]`` weights, usable as
``--config`` of ``reconstruct`` and ``experiments/ablation.py``):

- ``OUT.report.json``: weights per round, bootstrap mean / std / 2.5-97.5 % per term (of the
  selected weights, ``bootstrap``, and of the ranking fit itself, ``fit_bootstrap``), the
  fraction of vehicles whose truth beats all its wrong states under the paper's and the learned
  weights, the sampler's pose errors per round, the frames and CAD models learned from;
- ``OUT.png``: the weights with their bootstrap intervals beside the paper's;
- ``OUT.cache/round<r>/<frame>.npz``: per-frame terms (``--resume`` keeps them).

Only rendered scenes of the learning part: ``--held-out split.json`` (of
``experiments/cad_split.py``) refuses a root that shows any held-out CAD model.
"""

from __future__ import annotations

import dataclasses
import io
import json
import logging
import time
import zlib
from pathlib import Path

import numpy as np

from vehrecon_jax.errors import InputError
from vehrecon_jax.figure_text import without_machine_paths
from vehrecon_jax.inference.wrong_states import MIN_HEADING_DEG, MIN_POSITION_M

log = logging.getLogger(__name__)


@dataclasses.dataclass(frozen=True)
class LearningSettings:
    """How the weights are learned (the options of ``vehrecon learn-weights``).

    Attributes:
      variant, detector: the energy variant and the detector, as recorded in the report.
      rounds: rounds of fresh hard negatives (the sampler rerun with the latest weights).
      per_kind: wrong states drawn per kind and vehicle.
      bootstrap: bootstrap resamples over vehicles for the weights' intervals (0: none).
      seed: seed of the draws and of the sampler's frame keys.
      min_position_m, min_heading_deg: a state this far from the truth (either) is wrong.
      candidates: steps alpha in (0, 1] from the config's weights towards the fitted ones.
      max_loss_points: a candidate may lose at most this many points of t75 and theta5.
      select_by: the figure a step is chosen for (a key of :data:`SELECT_BY`).
      resume: keep the cached frames of an earlier run.
      progress: show a progress bar per round.
    """

    variant: str = "full"
    detector: str = "labels"
    rounds: int = 2
    per_kind: int = 12
    bootstrap: int = 200
    seed: int = 0
    min_position_m: float = MIN_POSITION_M
    min_heading_deg: float = MIN_HEADING_DEG
    candidates: tuple[float, ...] = (0.5, 1.0)
    max_loss_points: float = 2.0
    select_by: str = "t75_theta5"
    resume: bool = False
    progress: bool = True

    def __post_init__(self):
        if self.rounds < 1 or self.per_kind < 1 or self.bootstrap < 0:
            raise InputError(None, "--rounds and --per-kind must be >= 1, --bootstrap >= 0")
        # checked here, not after the sampler rounds (about 45 minutes) have run
        if self.select_by not in SELECT_BY:
            raise InputError(
                None, f"--select-by must be one of {', '.join(SELECT_BY)}, got {self.select_by!r}"
            )
        if not self.candidates or not all(0 < a <= 1 for a in self.candidates):
            raise InputError(None, f"--candidates must lie in (0, 1], got {self.candidates}")
        if not self.max_loss_points >= 0:
            raise InputError(None, f"the loss guard must be >= 0, got {self.max_loss_points}")

    def cache_record(self) -> dict:
        """The settings that shape a cached frame (the sampler's weights are in its config)."""
        names = ("variant", "detector", "per_kind", "seed", "min_position_m", "min_heading_deg")
        return {name: getattr(self, name) for name in names}


def weight_field(term: str) -> str:
    """The config field of a term's weight (imported late: ``--help`` needs no JAX)."""
    from vehrecon_jax.energy.total import WEIGHT_FIELD

    return WEIGHT_FIELD[term]


# -- the split ------------------------------------------------------------------------------------


def scene_models(root: Path) -> dict[str, list[str]]:
    """CAD model names of the vehicles of every frame (``vehicles/<id>.json`` of ``synth``)."""
    from vehrecon_jax.data.kitti import KittiDataset

    dataset = KittiDataset(root)
    models = {}
    for frame_id in dataset.frame_ids():
        path = dataset.root / "vehicles" / f"{frame_id}.json"
        if not path.is_file():
            continue
        try:
            records = json.loads(path.read_text()).get("vehicles", [])
            models[frame_id] = [str(r.get("cad_model", "")) for r in records]
        except (ValueError, AttributeError) as exc:
            raise InputError(path, f"not a vehicles record of `vehrecon synth`: {exc}") from None
    return models


def check_split(root: Path, split_path: Path) -> None:
    """Raises InputError when a frame of ``root`` shows a model of the split's held-out part."""
    try:
        split = json.loads(split_path.read_text())
        held_out = {entry["model"] for entry in split["benchmark"]}
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise InputError(
            split_path, f"not a split.json of experiments/cad_split.py: {exc}"
        ) from exc
    from vehrecon_jax.data.kitti import KittiDataset

    models = scene_models(root)
    if not models:
        raise InputError(root, "no vehicles/<id>.json records: cannot check the split")
    unrecorded = [f for f in KittiDataset(root).frame_ids() if f not in models]
    if unrecorded:  # a frame that cannot be checked could show a held-out model
        raise InputError(
            Path(root) / "vehicles" / f"{unrecorded[0]}.json",
            f"missing ({len(unrecorded)} frame(s) without a record): cannot check the split",
        )
    for frame_id, names in models.items():
        clash = sorted(set(names) & held_out)
        if clash:
            raise InputError(
                root / "vehicles" / f"{frame_id}.json",
                f"shows held-out CAD model(s) {clash} of {split_path}: learn on the learning part",
            )


# -- one frame ------------------------------------------------------------------------------------


def frame_seed(seed: int, round_index: int, frame_id: str) -> int:
    return zlib.crc32(f"{seed}/{round_index}/{frame_id}".encode()) & 0x7FFFFFFF


def frame_terms(
    reconstructor, frame, config, round_index: int, per_kind: int, terms_fn, key_index=None
):
    """Reconstructs one frame and returns the arrays of its matched vehicles (a dict), or None
    when no estimate matches a label. The sampler's key is the frame's folded with
    ``key_index`` (default ``round_index``)."""
    import jax

    from vehrecon_jax.eval.matching import match_by_iou
    from vehrecon_jax.geometry.label_pose import label_pose_to_state
    from vehrecon_jax.inference.wrong_states import (
        draw_wrong_states,
        pose_errors,
        with_states,
    )
    from vehrecon_jax.runs.frames import frame_key

    left, right = frame.load_stereo()
    calib = frame.load_calib()
    all_labels = frame.load_labels()
    wanted = {name.lower() for name in config.detect.label_types}  # the detector's rule
    labels = [label for label in all_labels if label.type.lower() in wanted]
    key_index = round_index if key_index is None else key_index
    key = jax.random.fold_in(frame_key(config.seed, frame.id), key_index)
    result = reconstructor.reconstruct_frame(
        left,
        right,
        calib,
        key=key,
        labels=all_labels,
        labels_source=frame.path("label_2", ".txt"),
    )
    if not result.estimates or not labels:
        return None
    boxes = np.array([e.detection.box for e in result.estimates])
    pairs = match_by_iou(boxes, np.array([label.bbox for label in labels]))
    if not pairs:
        return None
    rng = np.random.default_rng(frame_seed(config.seed, round_index, frame.id))
    rig = calib.rig
    rows, observations, candidates, errors = [], [], [], []
    for estimate_index, label_index, _ in pairs:
        estimate = result.estimates[estimate_index]
        label = labels[label_index]
        t_true, theta_true = label_pose_to_state(
            result.layout.frame, rig, label.location, label.rotation_y
        )
        shape = np.asarray(estimate.state.shape, dtype=np.float64)
        wrong = draw_wrong_states(rng, t_true, theta_true, shape, per_kind)
        t_est = np.asarray(estimate.state.translation, dtype=np.float64)
        h_est = float(estimate.state.heading)
        # the sampler's estimate and its front/back twin: the hard negatives
        wrong = with_states(
            wrong, [t_est, t_est], [h_est, h_est + np.pi], [shape, shape], t_true, theta_true
        )
        position_error, heading_error = pose_errors(t_est, h_est, t_true, theta_true)
        errors.append((float(position_error), float(heading_error)))
        rows.append(label_index)
        observations.append(result.observations[estimate_index])
        candidates.append((t_true, theta_true, shape, wrong))
    truth, wrong_values = terms_fn(observations, candidates)
    return {
        "label_rows": np.array(rows),
        "truth_terms": truth,
        "wrong_terms": wrong_values,
        "wrong_position_error": np.stack([c[3].position_error for c in candidates]),
        "wrong_heading_error": np.stack([c[3].heading_error for c in candidates]),
        "wrong_kind": np.stack([c[3].kind for c in candidates]),
        "estimate_errors": np.array(errors).reshape(-1, 2),
    }


def make_terms_fn(reconstructor):
    """``terms_fn(observations, candidates) -> (truth (V, K), wrong (V, J, K))``: the unweighted
    terms of every vehicle's true and wrong states, one jitted vmap over vehicles x states per
    frame (observations padded to the sampler's buckets, so it compiles once per bucket)."""
    import jax

    from vehrecon_jax.energy.total import active_terms, energy_terms
    from vehrecon_jax.inference.batching import stack_observations
    from vehrecon_jax.state import VehicleState

    model, cfg, smc = reconstructor.model, reconstructor.energy_config, reconstructor.config.sampler
    names = active_terms(cfg)

    def stacked(state, obs):
        values = energy_terms(state, obs, model, cfg)
        return jax.numpy.stack([values[name] for name in names], axis=-1)

    per_vehicle = jax.vmap(stacked, in_axes=(0, None))
    batched = jax.jit(jax.vmap(per_vehicle, in_axes=(0, 0)))

    def terms_fn(observations, candidates):
        batch, n_vehicles, n_padded = stack_observations(observations, smc)
        translation, heading, shape = [], [], []
        for t_true, theta_true, shape_true, wrong in candidates:
            translation.append(np.concatenate([np.asarray(t_true)[None], wrong.translation]))
            heading.append(np.concatenate([[theta_true], wrong.heading]))
            shape.append(np.concatenate([shape_true[None], wrong.shape]))
        pad = n_padded - n_vehicles
        translation = np.stack(translation + [translation[0]] * pad)
        heading = np.stack(heading + [heading[0]] * pad)
        shape = np.stack(shape + [shape[0]] * pad)
        states = VehicleState.create(translation, heading, shape)
        values = np.asarray(jax.device_get(batched(states, batch)), dtype=np.float64)[:n_vehicles]
        return values[:, 0], values[:, 1:]

    return terms_fn, names


# -- rounds ---------------------------------------------------------------------------------------


def _save_npz(path: Path, arrays: dict) -> None:
    from vehrecon_jax.data.atomic import atomic_write_bytes

    buffer = io.BytesIO()
    np.savez(buffer, **arrays)
    atomic_write_bytes(path, buffer.getvalue())


#: Each cache folder's record of what made its frames (:func:`check_cache_settings`).
CACHE_RECORD = "settings.json"


def cache_settings(settings: LearningSettings, config) -> dict:
    """What a cache folder's frames depend on: the learning settings that shape a frame and the
    run fingerprint of the config it was sampled with (its energy weights included), less the
    code commit (a long run survives an unrelated commit; the package version stays in)."""
    from vehrecon_jax.runs.fingerprint import run_fingerprint

    components = dict(run_fingerprint(config))
    components.pop("code_commit", None)
    return {"settings": settings.cache_record(), "config": components}


def check_cache_settings(folder: Path, settings: LearningSettings, config) -> None:
    """With ``--resume``, refuses a cache folder whose frames were made with other settings (a
    changed ``--per-kind``, CNN, config or the weights of an earlier round), naming what
    differs; then records this run's settings in ``folder/settings.json``. A folder without a
    record (made before records existed) is kept with a warning."""
    from vehrecon_jax.data.atomic import atomic_write_text
    from vehrecon_jax.runs.fingerprint import differences

    record = json.loads(json.dumps(cache_settings(settings, config)))  # tuples as lists
    path = folder / CACHE_RECORD
    cached = any(folder.glob("*.npz"))
    if settings.resume and cached:
        if not path.is_file():
            log.warning("%s has no %s: its frames are kept unchecked", folder, CACHE_RECORD)
        else:
            try:
                previous = json.loads(path.read_text())
            except ValueError as exc:
                raise InputError(path, f"not a settings record: {exc}") from None
            if previous != record:
                changed = differences(
                    previous.get("settings", {}), record["settings"]
                ) + differences(previous.get("config", {}), record["config"])
                raise InputError(
                    folder,
                    f"cached with other settings ({'; '.join(changed) or 'record differs'}): "
                    "resume with the same settings, or write to another --out",
                )
    elif not settings.resume and cached:
        for stale in folder.glob("*.npz"):  # redone below; never mixed with this run's frames
            stale.unlink()
    atomic_write_text(path, json.dumps(record, indent=1, sort_keys=True) + "\n")


def run_round(
    settings: LearningSettings,
    config,
    frames,
    round_index: int,
    cache: Path,
    folder_name=None,
    key_index=None,
) -> dict:
    """Reconstructs every frame with ``config`` and caches its terms; returns the frames'
    arrays by id (frames that failed are logged and skipped, see the report)."""
    from tqdm import tqdm

    from vehrecon_jax.pipeline import Reconstructor, load_cnn

    folder = cache / (folder_name or f"round{round_index}")
    folder.mkdir(parents=True, exist_ok=True)
    check_cache_settings(folder, settings, config)
    todo = [f for f in frames if not (settings.resume and (folder / f"{f.id}.npz").is_file())]
    arrays, failures = {}, {}
    if todo:
        reconstructor = Reconstructor(config, cnn=load_cnn(config))
        terms_fn, _ = make_terms_fn(reconstructor)
        desc = folder_name or f"round {round_index}"
        bar = tqdm(todo, desc=desc, unit="frame", disable=not settings.progress)
        for frame in bar:
            try:
                data = frame_terms(
                    reconstructor,
                    frame,
                    config,
                    round_index,
                    settings.per_kind,
                    terms_fn,
                    key_index,
                )
            except InputError as exc:
                failures[frame.id] = str(exc)
                log.warning("frame %s: %s", frame.id, exc)
                continue
            if data is None:
                data = {"empty": np.array(True)}
            _save_npz(folder / f"{frame.id}.npz", data)
    for frame in frames:
        path = folder / f"{frame.id}.npz"
        if path.is_file():
            with np.load(path) as loaded:
                if "empty" not in loaded:
                    arrays[frame.id] = {k: loaded[k] for k in loaded.files}
    return {"arrays": arrays, "failures": failures}


def pooled_problem(rounds: list[dict], min_position_m: float, min_heading_deg: float):
    """The ranking problem of every vehicle of every round (wrong states padded to one J); a
    state is wrong when it is ``min_position_m`` or ``min_heading_deg`` from the truth."""
    from vehrecon_jax.energy.weight_learning import make_problem
    from vehrecon_jax.inference.wrong_states import is_wrong

    entries = [a for r in rounds for a in r["arrays"].values()]
    groups = [
        f"{frame_id}/{row}"
        for r in rounds
        for frame_id, a in r["arrays"].items()
        for row in a["label_rows"]
    ]
    if not entries:
        raise InputError(None, "no vehicle of the scenes matched a label: nothing to learn from")
    j = max(e["wrong_terms"].shape[1] for e in entries)
    truth, wrong, mask, kind = [], [], [], []
    for e in entries:
        pad = j - e["wrong_terms"].shape[1]
        truth.append(e["truth_terms"])
        wrong.append(np.pad(e["wrong_terms"], ((0, 0), (0, pad), (0, 0))))
        wrong_mask = is_wrong(
            e["wrong_position_error"], e["wrong_heading_error"], min_position_m, min_heading_deg
        )
        mask.append(np.pad(wrong_mask, ((0, 0), (0, pad))))
        kind.append(np.pad(e["wrong_kind"], ((0, 0), (0, pad)), constant_values=-1))
    problem = make_problem(np.concatenate(truth), np.concatenate(wrong), np.concatenate(mask))
    return problem, np.concatenate(kind), np.array(groups)


def interpolated(start, fitted, informative, alpha: float) -> np.ndarray:
    """``(1 - alpha) start + alpha fitted``, the informative terms rescaled to the total they
    have in ``start`` (the ranking fixes only their ratios; for the paper's all-ones weights
    this is mean 1), the others kept at ``start``; ``alpha = 0`` gives ``start`` itself."""
    start = np.asarray(start, dtype=np.float64)
    weights = (1 - alpha) * start + alpha * np.asarray(fitted, dtype=np.float64)
    informative = np.asarray(informative, dtype=bool)
    total, start_total = weights[informative].sum(), start[informative].sum()
    if total > 0 and start_total > 0:
        weights[informative] *= start_total / total
    weights[~informative] = start[~informative]
    return weights


def weight_intervals(names, draws: np.ndarray) -> dict:
    """Per term of ``draws`` (resamples x terms): mean, std and the 2.5 / 97.5 % percentiles."""
    intervals = {}
    for k, name in enumerate(names):
        column = draws[:, k]
        intervals[name] = {
            "mean": float(column.mean()),
            "std": float(column.std(ddof=1)) if len(column) > 1 else 0.0,
            "p2.5": float(np.percentile(column, 2.5)),
            "p97.5": float(np.percentile(column, 97.5)),
        }
    return intervals


#: Sampler figures a candidate may not lose by more than ``--max-loss-points``.
GUARDED = ("t75_percent", "theta5_percent")


#: Selection criteria of ``--select-by``: the key to maximise (then the tie-breaker).
SELECT_BY = {
    "t75_theta5": lambda x: (x["t75_theta5_percent"], -x["median_position_m"]),
    "median_position": lambda x: (-x["median_position_m"], x["t75_theta5_percent"]),
}


def select_candidate(
    candidates: list[dict], max_loss_points: float, by: str = "t75_theta5"
) -> dict:
    """The candidate with the best ``by`` on the learning scenes (``t75_theta5``: the highest
    t75+theta5, ties to the lower median position error; ``median_position``: the lowest median
    position error, ties to the higher t75+theta5) among those within ``max_loss_points`` of the
    first (the config's weights) on every figure of :data:`GUARDED`; the first always
    qualifies."""
    reference = candidates[0]["sampler_on_learning_scenes"]
    if not reference.get("vehicles"):
        return candidates[0]

    def qualifies(candidate):
        summary = candidate["sampler_on_learning_scenes"]
        return summary.get("vehicles") and all(
            reference[m] - summary[m] <= max_loss_points for m in GUARDED
        )

    eligible = [c for c in candidates if qualifies(c)]
    return max(eligible, key=lambda c: SELECT_BY[by](c["sampler_on_learning_scenes"]))


def weights_config(config, names, weights):
    """``config`` with the energy weights of ``names`` set to ``weights``."""
    values = {}
    for name, value in zip(names, weights, strict=True):
        values[weight_field(name)] = float(value)
    return dataclasses.replace(config, energy=dataclasses.replace(config.energy, **values))


def sampler_summary(round_data: dict) -> dict:
    """Pose errors of the round's sampler estimates on the learning scenes (the evaluation's
    :func:`~vehrecon_jax.eval.pose.pose_summary`, under the report's key names)."""
    from vehrecon_jax.eval.pose import pose_summary

    errors = [a["estimate_errors"] for a in round_data["arrays"].values()]
    if not errors:
        return {"vehicles": 0}
    errors = np.concatenate(errors)
    summary = pose_summary(errors[:, 0], errors[:, 1])
    return {
        "vehicles": summary["n"],
        "median_position_m": summary["median_t_m"],
        "median_heading_deg": summary["median_theta_deg"],
        "t75_percent": summary["t75"],
        "theta5_percent": summary["theta5"],
        "t75_theta5_percent": summary["t75_theta5"],
        "flips_above_90deg": int(np.sum(errors[:, 1] > 90)),
    }


def win_rates(problem, kind, weights) -> dict:
    """Per kind of wrong state: the fraction the truth beats (lower energy) under ``weights``."""
    from vehrecon_jax.inference.wrong_states import KINDS

    gaps = np.einsum("njk,k->nj", problem.gaps, np.asarray(weights, dtype=np.float64))
    out = {}
    for index, name in enumerate((*KINDS, "sampler")):
        selected = problem.mask & (kind == index)
        if selected.any():
            out[name] = float(np.mean(gaps[selected] > 0))
    return out


def weights_toml(names, weights, report: dict, command: str) -> str:
    selection = report["selection"]
    lines = [
        "# Energy term weights learned by `vehrecon learn-weights` (docs/results.md, learned",
        "# energy weights). Use as --energy-weights (or --config) of `vehrecon reconstruct`",
        "# and experiments/ablation.py.",
        f"# command: {command}",
        f"# variant learned: {report['variant']}; {report['vehicles']} vehicles of "
        f"{report['frames']} frames of {report['root']}",
        f"# selected: {selection['selected']} ({selection['rule']})",
    ]
    for candidate in selection["candidates"]:
        summary = candidate["sampler_on_learning_scenes"]
        if summary.get("vehicles"):
            lines.append(
                f"#   {candidate['name']:10s} t75+theta5 {summary['t75_theta5_percent']:.1f} %, "
                f"t75 {summary['t75_percent']:.1f} %, theta5 {summary['theta5_percent']:.1f} %, "
                f"median {summary['median_position_m']:.2f} m / "
                f"{summary['median_heading_deg']:.1f} deg"
            )
    lines += [
        "# bootstrap over vehicles (mean +- std, 2.5-97.5 %):",
    ]
    for name in names:
        b = report["bootstrap"].get(name)
        if b:
            lines.append(
                f"#   {name}: {b['mean']:.3f} +- {b['std']:.3f} [{b['p2.5']:.3f}, {b['p97.5']:.3f}]"
            )
    if selection["selected"] == "config" and report.get("fit_bootstrap"):
        lines.append("# (the config's own weights were kept; the ranking fit, alpha 1, was:)")
        for name in names:
            b = report["fit_bootstrap"].get(name)
            if b:
                lines.append(
                    f"#   {name}: {report['fit_weights'][name]:.3f}, bootstrap {b['mean']:.3f} "
                    f"+- {b['std']:.3f} [{b['p2.5']:.3f}, {b['p97.5']:.3f}]"
                )
    lines += ["# Re-learn whenever the CNN, the shape model or a term changes.", "", "[energy]"]
    written = set()
    for name, value in zip(names, weights, strict=True):
        field = weight_field(name)
        if field not in written:
            lines.append(f"{field} = {float(value):.6g}")
            written.add(field)
    return "\n".join(lines) + "\n"


def weights_figure(path: Path, names, report: dict, command: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from vehrecon_jax.data.atomic import atomic_write_bytes

    learned = np.array([report["weights"][n] for n in names])
    selected = report["selection"]["selected"]
    pairs = list(zip(names, learned, strict=True))
    lo = np.array([report["bootstrap"].get(n, {}).get("p2.5", w) for n, w in pairs])
    hi = np.array([report["bootstrap"].get(n, {}).get("p97.5", w) for n, w in pairs])
    x = np.arange(len(names))
    fig, (ax, ax_gap) = plt.subplots(1, 2, figsize=(2.4 * len(names) + 3, 3.8))
    fitted = np.array([report["fit_weights"][n] for n in names])
    ax.bar(x - 0.27, np.ones(len(names)), width=0.27, label="paper (all 1)", color="0.75")
    ax.bar(x, fitted, width=0.27, label="ranking fit (alpha 1)", color="tab:orange")
    ax.bar(x + 0.27, learned, width=0.27, label=f"selected ({selected})", color="tab:blue")
    ax.errorbar(
        x + 0.27,
        learned,
        yerr=[learned - lo, hi - learned],
        fmt="none",
        color="k",
        capsize=3,
        label="bootstrap 2.5-97.5 %",
    )
    ax.set_xticks(x, names)
    ax.set_ylabel("relative weight (mean 1)")
    ax.set_title(
        f"{report['variant']}: {report['vehicles']} vehicles, {report['frames']} frames",
        fontsize=9,
    )
    ax.legend(fontsize=8)
    weighted = report["typical_weighted_gap"]
    for offset, key, colour in ((-0.2, "paper", "0.75"), (0.2, "learned", "tab:blue")):
        # a term without gaps (not learned) draws no bar
        values = [weighted[key][n] if weighted[key][n] > 0 else np.nan for n in names]
        ax_gap.bar(x + offset, values, width=0.4, label=key, color=colour)
    for i, name in enumerate(names):
        if not report["informative"][name]:
            ax_gap.annotate(
                "not learned\n(no gaps)",
                (i, 0.5),
                xycoords=("data", "axes fraction"),
                ha="center",
                fontsize=7,
                color="0.4",
            )
    ax_gap.set_yscale("log")
    ax_gap.set_xticks(x, names)
    ax_gap.set_ylabel("weight x median |E_k(wrong) - E_k(truth)|")
    ax_gap.set_title("how much each term decides", fontsize=9)
    ax_gap.legend(fontsize=8)
    fig.text(0.01, 0.005, without_machine_paths(command)[:160], fontsize=5, color="0.4")
    fig.tight_layout()
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=130)
    plt.close(fig)
    atomic_write_bytes(path, buffer.getvalue())


# -- the whole learning ---------------------------------------------------------------------------


def learn_term_weights(
    config, frames, root: Path, settings: LearningSettings, cache: Path, command: str
) -> tuple[tuple[str, ...], np.ndarray, dict]:
    """Rounds of sampler runs and ranking fits on ``frames`` (labelled frames of ``root``), then
    the step towards the fitted weights that the sampler prefers on the same frames; the
    per-frame terms are cached under ``cache`` (``settings.resume`` keeps them).

    Returns:
      (term names, the selected weights in that order, the report: every figure of
      ``OUT.report.json``).
    """
    from vehrecon_jax.energy.total import active_terms
    from vehrecon_jax.energy.weight_learning import (
        bootstrap_weights,
        fit_weights,
        scale_gaps,
        truth_wins,
    )
    from vehrecon_jax.pipeline import energy_config_for

    if not frames:
        raise InputError(root, "no frame with label_2/<id>.txt: nothing to learn from")
    has_cnn = config.cnn.enabled
    names = active_terms(energy_config_for(config.energy, has_cnn))
    started = time.perf_counter()

    rounds, fits, current = [], [], config
    for round_index in range(settings.rounds):
        round_started = time.perf_counter()
        rounds.append(run_round(settings, current, frames, round_index, cache))
        problem, kind, groups = pooled_problem(
            rounds, settings.min_position_m, settings.min_heading_deg
        )
        fit = fit_weights(problem)
        fits.append(
            {
                "round": round_index,
                "sampler_weights": {
                    n: float(getattr(current.energy, weight_field(n))) for n in names
                },
                "sampler_on_learning_scenes": sampler_summary(rounds[-1]),
                "weights": dict(zip(names, map(float, fit.weights), strict=True)),
                "temperature": fit.temperature,
                "loss": fit.loss,
                "converged": fit.converged,
                "vehicles_pooled": int(problem.gaps.shape[0]),
                "seconds": time.perf_counter() - round_started,
            }
        )
        log.info("round %d: weights %s", round_index, fits[-1]["weights"])
        current = weights_config(config, names, fit.weights)

    # the ranking fit says which way to move from the config's weights; how far is chosen by
    # the sampler itself on the learning scenes (paired: the same keys as round 0)
    start = np.array([getattr(config.energy, weight_field(n)) for n in names], dtype=np.float64)
    candidates = [
        {
            "name": "config",
            "alpha": 0.0,
            "weights": dict(zip(names, map(float, start), strict=True)),
            "sampler_on_learning_scenes": sampler_summary(rounds[0]),
        }
    ]
    for index, alpha in enumerate(settings.candidates):
        weights = interpolated(start, fit.weights, fit.informative, alpha)
        data = run_round(
            settings,
            weights_config(config, names, weights),
            frames,
            settings.rounds + index,
            cache,
            folder_name=f"candidate{index}_alpha{alpha:g}",
            key_index=0,
        )
        candidates.append(
            {
                "name": f"alpha={alpha:g}",
                "alpha": float(alpha),
                "weights": dict(zip(names, map(float, weights), strict=True)),
                "sampler_on_learning_scenes": sampler_summary(data),
            }
        )
    chosen = select_candidate(candidates, settings.max_loss_points, settings.select_by)
    alpha = chosen["alpha"]
    # exactly the weights the sampler was run with for the chosen candidate
    selected = np.array([chosen["weights"][n] for n in names], dtype=np.float64)
    log.info("selected %s: %s", chosen["name"], chosen["weights"])

    draws = (
        bootstrap_weights(problem, settings.bootstrap, settings.seed, groups=groups)
        if settings.bootstrap
        else None
    )
    bootstrap, fit_bootstrap = {}, {}
    if draws is not None and len(draws):
        # The interval of the selected weights, and of the ranking fit itself (alpha 1): when the
        # sampler keeps the config's weights (alpha 0) the first is a point, the second still
        # says how well the data pin the fit down.
        bootstrap = weight_intervals(
            names, np.stack([interpolated(start, d, fit.informative, alpha) for d in draws])
        )
        fit_bootstrap = weight_intervals(
            names, np.stack([interpolated(start, d, fit.informative, 1.0) for d in draws])
        )
    paper = np.ones(len(names))
    typical = np.where(fit.informative, scale_gaps(problem), 0.0)
    models = scene_models(root)
    used = sorted({m for f in frames for m in models.get(f.id, [])})
    report = {
        "command": command,
        "root": str(root),
        "variant": settings.variant,
        "detector": settings.detector,
        "wrong_if": {
            "position_m": settings.min_position_m,
            "heading_deg": settings.min_heading_deg,
        },
        "terms": list(names),
        "weights": dict(zip(names, map(float, selected), strict=True)),
        "fit_weights": dict(zip(names, map(float, fit.weights), strict=True)),
        "informative": dict(zip(names, map(bool, fit.informative), strict=True)),
        "selection": {
            "rule": f"best {settings.select_by} of the sampler on the learning scenes among the "
            f"candidates losing at most {settings.max_loss_points:g} points of t75 and of theta5 "
            "against the config's weights",
            "selected": chosen["name"],
            "candidates": candidates,
        },
        # median |E_k(wrong) - E_k(truth)|: the paper's all-ones weigh each term by it
        "typical_gap": dict(zip(names, map(float, typical), strict=True)),
        "typical_weighted_gap": {
            "paper": dict(zip(names, map(float, typical), strict=True)),
            "learned": dict(zip(names, map(float, typical * selected), strict=True)),
        },
        "temperature": fit.temperature,
        "bootstrap": bootstrap,
        "fit_bootstrap": fit_bootstrap,
        "bootstrap_resamples": int(0 if draws is None else len(draws)),
        "vehicles": int(len(set(groups))),
        "vehicle_rows": int(problem.gaps.shape[0]),
        "wrong_states": int(problem.mask.sum()),
        "frames": len(frames),
        "frame_ids": [f.id for f in frames],
        "cad_models": used,
        "truth_beats_all_wrong": {
            "paper": float(np.mean(truth_wins(problem, paper))),
            "learned": float(np.mean(truth_wins(problem, selected))),
            "fit": float(np.mean(truth_wins(problem, fit.weights))),
        },
        "truth_beats_wrong_by_kind": {
            "paper": win_rates(problem, kind, paper),
            "learned": win_rates(problem, kind, selected),
            "fit": win_rates(problem, kind, fit.weights),
        },
        "rounds": fits,
        "failures": {k: v for r in rounds for k, v in r["failures"].items()},
        "cnn_weights": config.cnn.weights_path or None,
        "shape_model": config.shape.asm_path or "default (package asset)",
        "seconds": time.perf_counter() - started,
    }
    return names, selected, report


def write_outputs(out: Path, names, selected, report: dict, command: str) -> Path:
    """``out`` (the weights TOML), ``OUT.report.json`` and the figure ``OUT.png``, each written
    atomically; returns the report's path."""
    from vehrecon_jax.data.atomic import atomic_write_text

    out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out, weights_toml(names, selected, report, command))
    report_path = out.with_name(out.name + ".report.json")
    atomic_write_text(report_path, json.dumps(report, indent=1) + "\n")
    weights_figure(out.with_suffix(".png"), names, report, command)
    return report_path
