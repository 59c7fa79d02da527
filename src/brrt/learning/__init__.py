"""Learning: VoxNet, the bottleneck regressor, the synthetic object set, training loops and checkpoints.

Names are imported lazily (PEP 562), so ``brrt.learning.objects`` can be used (e.g. in worker processes)
without importing torch.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "VoxNetConfig": "voxnet",
    "VoxNet": "voxnet",
    "BottleneckNetConfig": "voxnet",
    "BottleneckNet": "voxnet",
    "HeatmapNetConfig": "heatmap",
    "HeatmapNet": "heatmap",
    "param_count": "voxnet",
    "CLASS_NAMES": "objects",
    "ObjectScanConfig": "objects",
    "make_object_dataset": "objects",
    "object_parts": "objects",
    "scan_object": "objects",
    "PretrainSettings": "train",
    "resolve_device": "train",
    "train_classifier": "train",
    "train_regressor": "train",
    "predict_logits": "train",
    "predict_classes": "train",
    "confusion_matrix": "train",
    "save_checkpoint": "checkpoint",
    "load_checkpoint": "checkpoint",
    "Predictor": "predict",
    "check_inside": "predict",
    "load_predictor": "predict",
    "predict_scene": "predict",
    "sense_grid": "predict",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    try:
        module = _EXPORTS[name]
    except KeyError:
        raise AttributeError(f"module 'brrt.learning' has no attribute {name!r}") from None
    value = getattr(importlib.import_module(f"brrt.learning.{module}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))
