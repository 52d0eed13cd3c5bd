"""Training of the multi-branch CNN with optax (paper, "Parameter setting and training").

Optimiser: Adam with beta1 = 0.9, beta2 = 0.999, initial learning rate 1e-4 (``CNNConfig``),
multiplied by 0.1 after ``plateau_patience`` = 5 epochs without improvement of the validation
loss (reduce-on-plateau, decided on the host after each epoch and stored in the training state
so that a resumed run continues the same schedule). Batch norm statistics are updated in training
mode; dropout 0.5 on the fully connected layers. Augmentations of
:mod:`vehrecon_jax.cnn.augment` are drawn inside the jitted step from an explicit PRNG key.

Loss (the paper refers to Coenen et al. 2019 for it; our choice):

    L = w_H L_H + L_V + L_T
    L_H = mean over pixels and channels of (1 + w_+ y) BCE(sigmoid(z), y)
    L_V = (1/L) sum_l CE(p_l, bin_l(vartheta))      (one cross-entropy per hierarchy level)
    L_T = CE(Pi_T, tau)

with ``y`` the keypoint blobs and wireframe maps of :mod:`vehrecon_jax.cnn.targets` and
``w_+ = heatmap_pos_weight`` countering the sparsity of the positives.

Crops that carry only some labels (real KITTI crops, :mod:`vehrecon_jax.cnn.kitti_crops`) come
with two optional batch fields: ``heatmap_weight`` (B,), the per-crop weight of L_H (0: no
keypoint targets; L_H is then the weighted mean over crops), and ``type_mask`` (B, T), the set of
types the label allows, with ``L_T = -log sum_{t in set} Pi_T(t)`` (the cross-entropy for a
one-type set). Without them every crop has full targets, as before. Unlike the paper, which
trains the type branch separately on another data set, all branches are trained jointly here,
because the rendered crops carry every label.

When ``freeze_input_branch`` is set (imported ImageNet weights, as in the paper), the input
branch's parameters receive no updates and its batch norms stay in inference mode.
"""

from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path

import flax
import jax
import jax.numpy as jnp
import numpy as np
import optax
from flax import serialization
from tqdm import tqdm

from vehrecon_jax.cnn import augment
from vehrecon_jax.cnn.checkpoint import STATE_FILE, save_weights
from vehrecon_jax.cnn.metrics import Accumulator
from vehrecon_jax.cnn.model import (
    Architecture,
    MultiBranchCNN,
    init_variables,
    most_likely_viewpoint,
    viewpoint_bin,
)
from vehrecon_jax.cnn.targets import keypoint_heatmaps
from vehrecon_jax.data.atomic import atomic_write_bytes, atomic_write_text

INPUT_BRANCH = "input_branch"


@flax.struct.dataclass
class TrainState:
    params: dict
    batch_stats: dict
    opt_state: optax.OptState
    step: jnp.ndarray


def make_optimizer(cfg, params) -> optax.GradientTransformation:
    """Adam with an injectable learning rate; the input branch masked out when frozen."""
    adam = optax.inject_hyperparams(optax.adam)(
        learning_rate=cfg.learning_rate, b1=cfg.adam_b1, b2=cfg.adam_b2
    )
    if not cfg.freeze_input_branch:
        return adam
    labels = {k: ("frozen" if k == INPUT_BRANCH else "train") for k in params}
    return optax.multi_transform({"train": adam, "frozen": optax.set_to_zero()}, labels)


def set_learning_rate(opt_state, value: float):
    """Returns ``opt_state`` with the injected learning rate replaced (host side)."""

    def visit(state):
        hyper = getattr(state, "hyperparams", None)
        if isinstance(hyper, dict) and "learning_rate" in hyper:  # inject_hyperparams state
            hyper = dict(hyper)
            hyper["learning_rate"] = jnp.asarray(value, dtype=jnp.float32)
            return state._replace(hyperparams=hyper)
        if hasattr(state, "inner_states"):  # multi_transform (partition) state
            inner = {k: visit(v) for k, v in state.inner_states.items()}
            return state._replace(inner_states=inner)
        if hasattr(state, "inner_state"):  # masked wrappers
            return state._replace(inner_state=visit(state.inner_state))
        if isinstance(state, tuple) and not hasattr(state, "_fields"):
            return tuple(visit(s) for s in state)
        return state

    return visit(opt_state)


def heatmap_targets(batch: dict, size: int, cfg) -> jnp.ndarray:
    """(B, S, S, C_A + 4) keypoint blobs then wireframe maps, in [0, 1]."""
    blobs = keypoint_heatmaps(
        batch["keypoints"], batch["keypoint_visible"], size, cfg.keypoint_sigma * size
    )
    return jnp.concatenate([blobs, batch["wireframe"]], axis=-1)


def losses(outputs, batch: dict, arch: Architecture, cfg) -> dict:
    """The loss parts (see module doc) as scalars."""
    size = outputs.heatmap_logits.shape[1]
    target = heatmap_targets(batch, size, cfg)
    bce = optax.sigmoid_binary_cross_entropy(outputs.heatmap_logits, target)
    per_crop = jnp.mean((1.0 + cfg.heatmap_pos_weight * target) * bce, axis=(1, 2, 3))
    if "heatmap_weight" in batch:
        weight = batch["heatmap_weight"].astype(per_crop.dtype)
        heat = jnp.sum(weight * per_crop) / jnp.maximum(jnp.sum(weight), 1.0)
    else:
        heat = jnp.mean(per_crop)
    view = 0.0
    for logits, n in zip(outputs.viewpoint_level_logits, arch.viewpoint_levels, strict=False):
        labels = viewpoint_bin(batch["viewpoint"], n)
        view = view + jnp.mean(optax.softmax_cross_entropy_with_integer_labels(logits, labels))
    view = view / len(arch.viewpoint_levels)
    if "type_mask" in batch:  # -log of the probability of the label's set of types
        logits = outputs.type_logits
        in_set = jnp.where(batch["type_mask"], logits, -jnp.inf)
        typ = jnp.mean(jax.nn.logsumexp(logits, axis=-1) - jax.nn.logsumexp(in_set, axis=-1))
    else:
        typ = jnp.mean(
            optax.softmax_cross_entropy_with_integer_labels(outputs.type_logits, batch["type"])
        )
    total = cfg.heatmap_loss_weight * heat + view + typ
    return {"loss": total, "heatmap": heat, "viewpoint": view, "type": typ}


def to_float_batch(batch: dict) -> dict:
    """uint8 images / wireframe maps -> float32 in [0, 1]; other fields as arrays."""
    out = {k: jnp.asarray(v) for k, v in batch.items() if k != "box_wh"}
    out["images"] = out["images"].astype(jnp.float32) / 255.0
    out["wireframe"] = out["wireframe"].astype(jnp.float32) / 255.0
    return out


class Trainer:
    """Holds the model, the optimiser and the jitted steps for one architecture and config."""

    def __init__(
        self,
        arch: Architecture,
        cfg,
        keypoint_mirror: np.ndarray,
        input_size: int,
        augment: bool = True,
    ):
        self.arch, self.cfg, self.input_size = arch, cfg, int(input_size)
        self.augment = augment
        self.model = MultiBranchCNN(arch)
        self.keypoint_mirror = jnp.asarray(keypoint_mirror, dtype=jnp.int32)
        self._train_step = jax.jit(self._step)
        self._eval_step = jax.jit(self._evaluate)

    def init_state(self, key, variables=None) -> TrainState:
        if variables is None:
            variables = init_variables(self.arch, key, self.input_size)
        params = variables["params"]
        self.optimizer = make_optimizer(self.cfg, params)
        return TrainState(
            params=params,
            batch_stats=variables["batch_stats"],
            opt_state=self.optimizer.init(params),
            step=jnp.zeros((), jnp.int32),
        )

    def _apply_train(self, params, batch_stats, images, key):
        variables = {"params": params, "batch_stats": batch_stats}
        outputs, updates = self.model.apply(
            variables, images, train=True, mutable=["batch_stats"], rngs={"dropout": key}
        )
        new_stats = updates["batch_stats"]
        if self.cfg.freeze_input_branch:  # frozen branch: keep its (imported) statistics
            new_stats = dict(new_stats)
            new_stats[INPUT_BRANCH] = batch_stats[INPUT_BRANCH]
        return outputs, new_stats

    def _step(self, state: TrainState, batch: dict, key):
        k_aug, k_drop = jax.random.split(key)
        if self.augment:
            batch = augment.augment_batch(
                batch,
                k_aug,
                self.keypoint_mirror,
                self.cfg.max_occlusion,
                (self.cfg.gamma_min, self.cfg.gamma_max),
            )

        def objective(params):
            outputs, new_stats = self._apply_train(
                params, state.batch_stats, batch["images"], k_drop
            )
            parts = losses(outputs, batch, self.arch, self.cfg)
            return parts["loss"], (parts, new_stats)

        grads, (parts, new_stats) = jax.grad(objective, has_aux=True)(state.params)
        updates, opt_state = self.optimizer.update(grads, state.opt_state, state.params)
        params = optax.apply_updates(state.params, updates)
        new_state = TrainState(params, new_stats, opt_state, state.step + 1)
        return new_state, parts

    def _evaluate(self, params, batch_stats, batch):
        outputs = self.model.apply(
            {"params": params, "batch_stats": batch_stats}, batch["images"], train=False
        )
        parts = losses(outputs, batch, self.arch, self.cfg)
        return (
            parts,
            outputs.heatmaps,
            most_likely_viewpoint(outputs.viewpoint_probs),
            outputs.type_probs,
        )

    def train_step(self, state, batch, key):
        return self._train_step(state, batch, key)

    def evaluate(self, state_or_variables, data: dict, batch_size: int) -> dict:
        """Mean validation loss parts and the figures of :mod:`vehrecon_jax.cnn.metrics`."""
        if isinstance(state_or_variables, TrainState):
            params, stats = state_or_variables.params, state_or_variables.batch_stats
        else:
            params, stats = state_or_variables["params"], state_or_variables["batch_stats"]
        acc = Accumulator()
        sums: dict[str, float] = {}
        n = len(data["images"])
        for start in range(0, n, batch_size):
            raw = {k: v[start : start + batch_size] for k, v in data.items()}
            parts, heat, mode, types = self._eval_step(params, stats, to_float_batch(raw))
            m = len(raw["images"])
            for k, v in parts.items():
                sums[k] = sums.get(k, 0.0) + float(v) * m
            acc.add(np.asarray(heat), np.asarray(mode), np.asarray(types), raw)
        figures = acc.result()
        figures.update({f"val_{k}": v / max(n, 1) for k, v in sums.items()})
        return figures


def fit(
    trainer: Trainer,
    train_data: dict,
    val_data: dict,
    out_dir,
    meta: dict,
    resume: bool = True,
    time_limit_s: float | None = None,
    progress: bool = True,
    initial_variables=None,
    epochs: int | None = None,
) -> dict:
    """Trains up to ``epochs`` (default ``cfg.epochs``) epochs or ``time_limit_s``, checkpointing
    every epoch.

    Resumes from ``out_dir/train_state.msgpack`` when present and ``resume``. Writes the final
    and the best (lowest validation loss) weights: ``out_dir`` holds the last epoch's,
    ``out_dir/best`` the best. Returns the history (a list of per-epoch dicts) and the best figures.
    """
    cfg = trainer.cfg
    n_epochs = cfg.epochs if epochs is None else int(epochs)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    key = jax.random.key(cfg.seed)
    key, k_init = jax.random.split(key)
    state = trainer.init_state(k_init, initial_variables)
    record = {
        "epoch": 0,
        "best_val_loss": float("inf"),
        "epochs_since_best": 0,
        "learning_rate": float(cfg.learning_rate),
        "key": np.asarray(jax.random.key_data(key)),
        "elapsed_s": 0.0,
    }
    history: list[dict] = []
    state_path = out / STATE_FILE
    if resume and state_path.is_file():
        target = {"state": state, "record": record}
        restored = serialization.from_bytes(target, state_path.read_bytes())
        state, record = restored["state"], restored["record"]
        record = {k: (v if k == "key" else np.asarray(v).item()) for k, v in record.items()}
        history = (
            json.loads((out / "history.json").read_text())
            if (out / "history.json").is_file()
            else []
        )
    key = jax.random.wrap_key_data(jnp.asarray(record["key"]))
    n = len(train_data["images"])
    steps_per_epoch = max(n // cfg.batch_size, 1)
    start_time = time.time() - float(record["elapsed_s"])
    # one generator for the whole run, each epoch's order its next permutation; a resumed run
    # replays the permutations of the epochs done, so it draws the order an unstopped run would
    rng = np.random.default_rng(cfg.seed)
    for _ in range(int(record["epoch"])):
        rng.permutation(n)
    while int(record["epoch"]) < n_epochs:
        if time_limit_s is not None and time.time() - start_time > time_limit_s:
            break
        epoch = int(record["epoch"])
        order = rng.permutation(n)
        bar = tqdm(
            range(steps_per_epoch),
            desc=f"epoch {epoch + 1}/{n_epochs}",
            disable=not progress,
            leave=False,
        )
        running = 0.0
        for i in bar:
            idx = np.sort(order[i * cfg.batch_size : (i + 1) * cfg.batch_size])
            batch = to_float_batch({k: v[idx] for k, v in train_data.items()})
            key, k_step = jax.random.split(key)
            state, parts = trainer.train_step(state, batch, k_step)
            running += float(parts["loss"])
            bar.set_postfix(loss=f"{running / (i + 1):.4f}", lr=f"{record['learning_rate']:.0e}")
        bar.close()
        figures = trainer.evaluate(state, val_data, cfg.batch_size)
        entry = {
            "epoch": epoch + 1,
            "train_loss": running / steps_per_epoch,
            "learning_rate": record["learning_rate"],
            "elapsed_s": time.time() - start_time,
        }
        entry.update(figures)
        history.append(entry)
        variables = {"params": state.params, "batch_stats": state.batch_stats}
        if figures["val_loss"] < record["best_val_loss"]:
            record["best_val_loss"] = figures["val_loss"]
            record["epochs_since_best"] = 0
            save_weights(
                out / "best",
                variables,
                trainer.arch,
                trainer.input_size,
                dict(meta, epoch=epoch + 1, validation=figures),
            )
        else:
            record["epochs_since_best"] = int(record["epochs_since_best"]) + 1
            if record["epochs_since_best"] >= cfg.plateau_patience:  # reduce on plateau
                record["learning_rate"] = float(record["learning_rate"]) * cfg.plateau_factor
                record["epochs_since_best"] = 0
                state = state.replace(
                    opt_state=set_learning_rate(state.opt_state, record["learning_rate"])
                )
        record["epoch"] = epoch + 1
        record["key"] = np.asarray(jax.random.key_data(key))
        record["elapsed_s"] = time.time() - start_time
        save_weights(
            out,
            variables,
            trainer.arch,
            trainer.input_size,
            dict(meta, epoch=epoch + 1, validation=figures),
        )
        atomic_write_bytes(state_path, serialization.to_bytes({"state": state, "record": record}))
        atomic_write_text(out / "history.json", json.dumps(history, indent=2) + "\n")
        if progress:
            tqdm.write(
                f"epoch {epoch + 1}: train {entry['train_loss']:.4f} val {figures['val_loss']:.4f}"
                f" pck {figures['keypoint_pck_0_1']:.3f} vp22.5 {figures['viewpoint_acc_22_5']:.3f}"
                f" type1 {figures['type_top1']:.3f}"
            )
    return {"history": history, "record": record}


def config_record(cfg) -> dict:
    return dataclasses.asdict(cfg)
