from __future__ import annotations

import dataclasses
import json

import jax
import numpy as np
import optax
import pytest

from tests.cnn.tiny import SIZE, TINY, random_batch
from vehrecon_jax.cnn.augment import appearance_mirror
from vehrecon_jax.cnn.checkpoint import load_weights
from vehrecon_jax.cnn.train import Trainer, fit, make_optimizer, set_learning_rate, to_float_batch
from vehrecon_jax.config import CNNConfig
from vehrecon_jax.shape import topology as topo

MIRROR_A = appearance_mirror(topo.APPEARANCE, topo.MIRROR)
CFG = CNNConfig(input_size=SIZE, batch_size=4, epochs=2, learning_rate=3e-3, n_train=8, n_val=4)


@pytest.fixture(scope="module")
def trainer():
    return Trainer(TINY, CFG, MIRROR_A, SIZE)


def test_a_few_steps_on_a_tiny_batch_reduce_the_loss(trainer):
    base = trainer.init_state(jax.random.key(0))
    batch = to_float_batch(random_batch(4, seed=1))
    probe = jax.random.key(5)  # the same augmentation and dropout draw before and after
    _, before = trainer.train_step(base, batch, probe)
    state, key = base, jax.random.key(2)
    for _ in range(12):
        key, k = jax.random.split(key)
        state, parts = trainer.train_step(state, batch, k)
        assert np.isfinite(float(parts["loss"]))
    _, after = trainer.train_step(state, batch, probe)
    assert float(after["loss"]) < 0.8 * float(before["loss"])
    assert float(after["heatmap"]) < float(before["heatmap"])
    assert int(state.step) == 12


def test_fit_checkpoints_and_resumes(tmp_path, trainer):
    train, val = random_batch(8, seed=3), random_batch(4, seed=4)
    first = fit(trainer, train, val, tmp_path, {"note": "test"}, epochs=1, progress=False)
    assert [h["epoch"] for h in first["history"]] == [1]
    arch, variables, meta = load_weights(tmp_path)
    assert arch == TINY and meta["input_size"] == SIZE and meta["note"] == "test"
    assert meta["validation"]["n_crops"] == 4
    resumed = fit(trainer, train, val, tmp_path, {"note": "test"}, epochs=2, progress=False)
    assert [h["epoch"] for h in resumed["history"]] == [1, 2]
    history = json.loads((tmp_path / "history.json").read_text())
    assert [h["epoch"] for h in history] == [1, 2]
    assert (tmp_path / "best" / "weights.msgpack").is_file()
    for key in ("keypoint_pck_0_1", "viewpoint_acc_22_5", "viewpoint_acc_45", "type_top1"):
        assert 0.0 <= history[-1][key] <= 1.0


def test_a_resumed_run_is_the_uninterrupted_run(tmp_path, trainer):
    """Stopping after epoch 1 and resuming gives the weights, history and figures of a run that
    never stopped: the data order, augmentation key, optimiser state and schedule survive."""
    train, val = random_batch(12, seed=5), random_batch(4, seed=6)
    whole = fit(trainer, train, val, tmp_path / "whole", {}, epochs=3, progress=False)
    fit(trainer, train, val, tmp_path / "parts", {}, epochs=1, progress=False)
    parts = fit(trainer, train, val, tmp_path / "parts", {}, epochs=3, progress=False)
    _, a, _ = load_weights(tmp_path / "whole")
    _, b, _ = load_weights(tmp_path / "parts")
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b), strict=True):
        np.testing.assert_array_equal(x, y)
    for h, g in zip(whole["history"], parts["history"], strict=True):
        assert h["train_loss"] == g["train_loss"] and h["val_loss"] == g["val_loss"]


def test_reduce_on_plateau_sets_the_learning_rate():
    cfg = dataclasses.replace(CFG, freeze_input_branch=True)
    params = {"input_branch": {"w": np.ones(3)}, "type_branch": {"w": np.ones(2)}}
    for c in (CFG, cfg):
        opt = make_optimizer(c, params)
        state = set_learning_rate(opt.init(params), 1e-5)
        grads = {"input_branch": {"w": np.ones(3)}, "type_branch": {"w": np.ones(2)}}
        updates, _ = opt.update(grads, state, params)
        # Adam's first step moves every trained parameter by about the learning rate.
        np.testing.assert_allclose(np.abs(updates["type_branch"]["w"]), 1e-5, rtol=1e-3)
        frozen = np.abs(updates["input_branch"]["w"])
        if c.freeze_input_branch:
            assert np.all(frozen == 0)
        else:
            np.testing.assert_allclose(frozen, 1e-5, rtol=1e-3)
    assert isinstance(make_optimizer(CFG, params), optax.GradientTransformation)
