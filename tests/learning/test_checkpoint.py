"""Checkpoints carry their config, load with weights_only=True and rebuild the same network."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from brrt.errors import BrrtInputError
from brrt.learning.checkpoint import load_checkpoint, save_checkpoint
from brrt.learning.voxnet import BottleneckNet, BottleneckNetConfig, VoxNet, VoxNetConfig


@pytest.mark.parametrize("kind", ["voxnet", "bottleneck"])
def test_round_trip_gives_identical_outputs(tmp_path, kind):
    torch.manual_seed(3)
    if kind == "voxnet":
        model = VoxNet(VoxNetConfig(n_classes=4, fc_hidden=64, hidden_activation="leaky_relu")).eval()
        inputs = (torch.rand(2, 1, 32, 32, 32) * 2 - 1,)
    else:
        model = BottleneckNet(BottleneckNetConfig(backbone=VoxNetConfig(n_classes=4), fc_hidden=32)).eval()
        inputs = (torch.rand(2, 1, 32, 32, 32) * 2 - 1, torch.rand(2, 6))
    path = tmp_path / "sub" / "model.pt"
    save_checkpoint(path, model, model.config, {"class_names": ["a", "b"], "acc": 0.5, "shape": (1, 2)})
    assert [p.name for p in path.parent.iterdir()] == ["model.pt"]  # no temporary left behind

    raw = torch.load(path, weights_only=True)
    assert raw["model_type"] == type(model).__name__
    assert isinstance(raw["model_config"], dict)

    loaded, config, extra = load_checkpoint(path)
    assert type(loaded) is type(model) and config == model.config
    assert extra == {"class_names": ["a", "b"], "acc": 0.5, "shape": (1, 2)}
    assert not loaded.training
    with torch.no_grad():
        assert torch.equal(model(*inputs), loaded(*inputs))
    if kind == "bottleneck":  # freezing is rebuilt from the config
        assert all(not p.requires_grad for p in loaded.features.parameters())


def test_missing_and_corrupt_files_are_clear_errors(tmp_path):
    with pytest.raises(BrrtInputError, match="not found"):
        load_checkpoint(tmp_path / "nope.pt")
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"definitely not a checkpoint")
    with pytest.raises(BrrtInputError, match="bad.pt"):
        load_checkpoint(bad)
    good = tmp_path / "good.pt"
    save_checkpoint(good, VoxNet(), VoxNetConfig(), {})
    trunc = tmp_path / "trunc.pt"
    trunc.write_bytes(good.read_bytes()[:5000])
    with pytest.raises(BrrtInputError, match="trunc.pt"):
        load_checkpoint(trunc)


def test_a_torch_file_of_other_objects_is_not_a_checkpoint_and_the_message_gives_no_unsafe_advice(tmp_path):
    import fractions

    path = tmp_path / "objects.pt"
    torch.save({"model_type": fractions.Fraction(1, 3)}, path)  # a class weights_only=True refuses to unpickle
    with pytest.raises(BrrtInputError) as info:
        load_checkpoint(path)
    text = str(info.value)
    assert text.startswith(f"{path}: not a brrt checkpoint") and "\n" not in text
    assert "weights_only` set to `False`" not in text and "arbitrary code" not in text  # torch's own advice


def test_inconsistent_checkpoints_are_rejected(tmp_path):
    path = tmp_path / "m.pt"
    save_checkpoint(path, VoxNet(VoxNetConfig(n_classes=3)), VoxNetConfig(n_classes=3), {})
    payload = torch.load(path, weights_only=True)
    payload["model_config"]["n_classes"] = 5  # weights no longer fit the config
    torch.save(payload, path)
    with pytest.raises(BrrtInputError, match="do not match"):
        load_checkpoint(path)
    payload["model_config"] = {"n_klasses": 3}
    torch.save(payload, path)
    with pytest.raises(BrrtInputError, match="n_klasses"):
        load_checkpoint(path)
    payload["model_type"] = "ResNet"
    torch.save(payload, path)
    with pytest.raises(BrrtInputError, match="unknown model_type"):
        load_checkpoint(path)


def test_save_rejects_values_weights_only_cannot_load(tmp_path):
    with pytest.raises(BrrtInputError, match="extra.arr"):
        save_checkpoint(tmp_path / "m.pt", VoxNet(), VoxNetConfig(), {"arr": np.zeros(3)})
    with pytest.raises(BrrtInputError, match="VoxNetConfig"):
        save_checkpoint(tmp_path / "m.pt", VoxNet(), BottleneckNetConfig(), {})
    assert not (tmp_path / "m.pt").exists()
