"""Training loops: a tiny classification run learns, is reproducible; early stopping stops on a plateau."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from torch import nn
from torch.utils.data import TensorDataset

from brrt.config import from_mapping
from brrt.errors import BrrtInputError, ConfigError
from brrt.learning.objects import make_object_dataset
from brrt.learning.train import (
    PretrainSettings,
    confusion_matrix,
    predict_classes,
    resolve_device,
    train_classifier,
    train_regressor,
)
from brrt.learning.voxnet import VoxNet, VoxNetConfig
from tests.conftest import REPO


@pytest.fixture(scope="module")
def three_classes():
    classes = ["pole", "box", "ring"]
    tr_ss, te_ss = np.random.SeedSequence(11).spawn(2)
    xtr, ytr, _ = make_object_dataset(10, np.random.default_rng(tr_ss), views=2, classes=classes)
    xte, yte, _ = make_object_dataset(6, np.random.default_rng(te_ss), views=1, classes=classes)
    return (TensorDataset(torch.from_numpy(xtr), torch.from_numpy(ytr)),
            TensorDataset(torch.from_numpy(xte), torch.from_numpy(yte)))  # fmt: skip


def _fit(train, test, epochs, seed=1):
    torch.manual_seed(seed)
    model = VoxNet(VoxNetConfig(n_classes=3))
    state, threads = torch.get_rng_state(), torch.get_num_threads()
    hist = train_classifier(model, train, test, epochs=epochs, lr=3e-3, batch_size=16, seed=seed, threads=1)
    # the loop restores the caller's RNG state and thread setting
    assert torch.equal(torch.get_rng_state(), state) and torch.get_num_threads() == threads
    return model, hist


def test_tiny_classifier_beats_chance_clearly_and_is_reproducible(three_classes):
    train, test = three_classes  # 60 training scans, 18 held-out objects
    model, hist = _fit(train, test, epochs=5)
    assert hist["epoch"] == [1, 2, 3, 4, 5]
    assert hist["test_accuracy"][-1] >= 0.6  # chance is 1/3
    assert hist["test_loss"][-1] < np.log(3)  # better than a uniform guess
    assert hist["train_loss"][-1] < hist["train_loss"][0]
    pred = predict_classes(model, test)
    assert np.isclose((pred == test.tensors[1].numpy()).mean(), hist["test_accuracy"][-1])
    # same seed, fewer epochs: exactly the same first epochs
    _, hist2 = _fit(train, test, epochs=2)
    assert hist2["train_loss"] == hist["train_loss"][:2]
    assert hist2["test_loss"] == hist["test_loss"][:2]


def _linear_data(n=240, seed=0):
    g = torch.Generator().manual_seed(seed)
    x = torch.randn(n, 4, generator=g)
    w = torch.tensor([[1.0, -2.0], [0.5, 0.0], [0.0, 1.0], [3.0, 0.5]])
    y = x @ w + 0.3 * torch.randn(n, 2, generator=g)
    return TensorDataset(x, y)


def test_regressor_early_stopping_stops_on_a_plateau_and_restores_the_best():
    torch.manual_seed(0)
    model = nn.Linear(4, 2)
    train, val = _linear_data(200, seed=0), _linear_data(50, seed=1)
    hist = train_regressor(model, train, val, epochs=300, lr=5e-2, batch_size=16, patience=4,
                           min_delta=1e-3, seed=0)  # fmt: skip
    n = len(hist["epoch"])
    assert hist["stopped_early"] and n < 300
    assert n == hist["best_epoch"] + 4  # patience epochs without improvement after the best
    assert hist["best_val_loss"] == min(hist["val_loss"]) < 0.5 * hist["val_loss"][0]
    assert hist["best_val_loss"] < 0.2  # near the noise floor 0.09
    x, y = val.tensors
    with torch.no_grad():  # the best epoch's weights are back
        assert np.isclose(float(nn.functional.mse_loss(model(x), y)), hist["best_val_loss"], rtol=1e-5)


def test_regressor_runs_all_epochs_while_it_keeps_improving():
    torch.manual_seed(0)
    model = nn.Linear(4, 2)
    hist = train_regressor(model, _linear_data(), epochs=5, lr=1e-3, batch_size=16, patience=3, seed=0)
    assert len(hist["epoch"]) == 5 and not hist["stopped_early"]
    assert hist["n_train"] == 216 and hist["n_val"] == 24  # a held-out 10 % split
    assert all(b < a for a, b in zip(hist["val_loss"], hist["val_loss"][1:]))


def test_a_diverging_fit_stops_at_its_first_non_finite_loss():
    from brrt.learning.train import check_finite_loss

    check_finite_loss(0.5, 3, 1e-3)  # finite: nothing happens
    for loss in (float("nan"), float("inf")):
        with pytest.raises(BrrtInputError, match=r"diverged: training loss (nan|inf) at epoch 7 with learning rate 1e"):
            check_finite_loss(loss, 7, 1e9)
    ds = _linear_data()
    # Adam moves each weight by about lr a step: at 1e30 the float32 squared error overflows in the first epoch
    with pytest.raises(BrrtInputError, match="the fit diverged: training loss (nan|inf) at epoch 1 "):
        train_regressor(nn.Linear(4, 2), ds, ds, epochs=50, lr=1e30, progress=False)


def test_confusion_matrix_counts():
    cm = confusion_matrix([0, 0, 1, 2, 2], [0, 1, 1, 2, 0], 3)
    assert cm.tolist() == [[1, 1, 0], [0, 1, 0], [1, 0, 1]]
    with pytest.raises(BrrtInputError):
        confusion_matrix([0, 3], [0, 0], 3)


def test_device_setting(monkeypatch):
    assert resolve_device("cpu").type == "cpu"
    with pytest.raises(BrrtInputError, match="only 'cpu'"):
        resolve_device("mps")
    with pytest.raises(BrrtInputError, match=r"^config key 'pretrain\.device': device 'mps': only 'cpu'"):
        resolve_device("mps", "pretrain.device")
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)  # asserted on a machine with CUDA too
    with pytest.raises(BrrtInputError, match="CUDA is not available"):
        resolve_device("cuda")


def test_pretrain_defaults_file_instantiates_and_unknown_keys_fail():
    import yaml

    data = yaml.safe_load((REPO / "conf" / "pretrain" / "default.yaml").read_text())
    s = from_mapping(PretrainSettings, data, "pretrain")
    assert s.epochs == 20 and s.device == "cpu" and s.classes is None
    with pytest.raises(ConfigError, match="pretrain.epochz"):
        from_mapping(PretrainSettings, {**data, "epochz": 3}, "pretrain")
    with pytest.raises(ConfigError, match="pretrain.device"):
        from_mapping(PretrainSettings, {**data, "device": "gpu"}, "pretrain")
