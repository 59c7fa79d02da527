"""The pretrain stage on a tiny config: every declared output is written and consistent."""

from __future__ import annotations

import csv
import json

import numpy as np
import torch

from brrt.learning.checkpoint import load_checkpoint
from pipeline.pretrain import run


def test_pretrain_stage_writes_its_outputs(tmp_path):
    cfg = {
        "pretrain": {
            "n_per_class_train": 4, "n_per_class_test": 2, "views": 2, "classes": ["pole", "box", "ring"],
            "epochs": 2, "batch_size": 8, "lr": 1e-3, "seed": 3, "threads": 2, "device": "cpu",
            "save_dataset": True,
        },
        "paths": {"data": "data", "reports": "reports"},
    }  # fmt: skip
    run(cfg, tmp_path)
    data, reports = tmp_path / "data" / "pretrain", tmp_path / "reports"

    model, config, extra = load_checkpoint(data / "voxnet.pt")
    assert config.n_classes == 3 and extra["class_names"] == ["pole", "box", "ring"]

    with np.load(data / "objects.npz") as npz:
        assert npz["x_train"].shape == (3 * 4 * 2, 1, 32, 32, 32) and npz["x_test"].shape == (3 * 2 * 2, 1, 32, 32, 32)
        assert npz["class_names"].tolist() == ["pole", "box", "ring"]
        x_test, y_test = npz["x_test"], npz["y_test"]

    rep = json.loads((reports / "pretrain.json").read_text())
    assert rep["n_train"] == 24 and rep["n_test"] == 12 and rep["epochs"] == 2 and rep["params"] == model.param_count()
    assert set(rep["per_class_accuracy"]) == {"pole", "box", "ring"}
    with torch.no_grad():  # the reported accuracy is the saved model's on the saved test set
        pred = model(torch.from_numpy(x_test)).argmax(1).numpy()
    assert np.isclose(rep["test_accuracy"], (pred == y_test).mean())
    assert np.isclose(extra["test_accuracy"], rep["test_accuracy"])

    rows = list(csv.DictReader((reports / "pretrain_history.csv").open()))
    assert [int(r["epoch"]) for r in rows] == [1, 2]
    assert np.isclose(float(rows[-1]["test_accuracy"]), rep["test_accuracy"], atol=1e-6)
    png = reports / "figures" / "pretrain" / "confusion.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
