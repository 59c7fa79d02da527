"""Checkpoints that carry their own config (nanoGPT style), loadable with ``torch.load(weights_only=True)``.

A checkpoint is a plain dict::

    {"format": 1, "model_type": "VoxNet" | "BottleneckNet" | "HeatmapNet", "model_config": asdict(config),
     "state_dict": {name: tensor}, "extra": {...}}

holding only tensors and plain Python values (dict, list, tuple, str, int, float, bool, None), so that the
restricted unpickler of ``torch.load(path, weights_only=True)`` reads it. :func:`load_checkpoint` rebuilds
exactly the stored network from ``model_config`` (unknown or mistyped keys are errors) and loads the weights
strictly.
"""

from __future__ import annotations

import dataclasses
import io
import math
import os
import pickle
import zipfile
from pathlib import Path
from typing import Any

import torch
from torch import nn

from brrt.atomic import atomic_write_bytes
from brrt.config import from_mapping
from brrt.errors import BrrtInputError
from brrt.learning.heatmap import HeatmapNet, HeatmapNetConfig
from brrt.learning.voxnet import BottleneckNet, BottleneckNetConfig, VoxNet, VoxNetConfig

__all__ = ["save_checkpoint", "load_checkpoint", "MODEL_TYPES", "CHECKPOINT_FORMAT"]

CHECKPOINT_FORMAT = 1

MODEL_TYPES: dict[str, tuple[type[nn.Module], type]] = {
    "VoxNet": (VoxNet, VoxNetConfig),
    "BottleneckNet": (BottleneckNet, BottleneckNetConfig),
    "HeatmapNet": (HeatmapNet, HeatmapNetConfig),
}
"""model_type -> (module class, config dataclass)."""


def _plain(value: Any, where: str) -> Any:
    """Check that ``value`` is made of tensors and plain Python values only (tuples kept, numbers finite)."""
    if value is None or isinstance(value, (bool, int, str)):
        return value
    if isinstance(value, float):
        if not math.isfinite(value):
            raise BrrtInputError(f"checkpoint {where}: non-finite number {value!r}")
        return value
    if isinstance(value, torch.Tensor):
        return value.detach().cpu()
    if isinstance(value, (list, tuple)):
        out = [_plain(v, f"{where}[{i}]") for i, v in enumerate(value)]
        return tuple(out) if isinstance(value, tuple) else out
    if isinstance(value, dict):
        for k in value:
            if not isinstance(k, str):
                raise BrrtInputError(f"checkpoint {where}: keys must be strings, got {k!r}")
        return {k: _plain(v, f"{where}.{k}") for k, v in value.items()}
    raise BrrtInputError(
        f"checkpoint {where}: {type(value).__name__} is not a tensor or plain Python value "
        "(convert numpy values with .tolist() or torch.as_tensor)"
    )


def _model_type(model: nn.Module) -> str:
    for name, (cls, _) in MODEL_TYPES.items():
        if type(model) is cls:
            return name
    raise BrrtInputError(f"save_checkpoint: unsupported model type {type(model).__name__} "
                         f"(known: {sorted(MODEL_TYPES)})")


def save_checkpoint(path: str | os.PathLike, model: nn.Module, config: Any = None, extra: dict | None = None) -> Path:
    """Write ``model`` (weights), its ``config`` (default ``model.config``) and ``extra`` atomically to ``path``.

    ``extra`` is any metadata made of tensors and plain Python values (metrics, class names, settings).
    Returns the path.
    """
    model_type = _model_type(model)
    config = config if config is not None else getattr(model, "config", None)
    expected = MODEL_TYPES[model_type][1]
    if not isinstance(config, expected):
        raise BrrtInputError(f"save_checkpoint: a {model_type} needs a {expected.__name__}, "
                             f"got {type(config).__name__}")
    if config != getattr(model, "config", config):
        raise BrrtInputError("save_checkpoint: config differs from the model's own config")
    payload = {
        "format": CHECKPOINT_FORMAT,
        "model_type": model_type,
        "model_config": _plain(dataclasses.asdict(config), "model_config"),
        "state_dict": {k: v.detach().cpu().clone() for k, v in model.state_dict().items()},
        "extra": _plain(dict(extra or {}), "extra"),
    }
    buf = io.BytesIO()
    torch.save(payload, buf)
    return atomic_write_bytes(path, buf.getvalue())


def load_checkpoint(path: str | os.PathLike, map_location: str | torch.device = "cpu") -> tuple[nn.Module, Any, dict]:
    """Rebuild the network stored at ``path``: ``(model in eval mode, config, extra)``.

    Raises :class:`BrrtInputError` naming the file when it is missing, not a checkpoint, or inconsistent
    (unknown model type, bad config, weights that do not fit the config).
    """
    path = Path(path)
    if not path.is_file():
        raise BrrtInputError(f"{path}: checkpoint file not found")
    if not zipfile.is_zipfile(path):  # torch.save writes a zip archive; torch.load reads anything else as a pickle
        raise BrrtInputError(f"{path}: not a brrt checkpoint (not a complete zip archive: truncated, or not written "
                             "by torch.save)")
    try:
        payload = torch.load(path, map_location=map_location, weights_only=True)
    except pickle.UnpicklingError as exc:  # torch's text here advises weights_only=False, which is not for users
        raise BrrtInputError(f"{path}: not a brrt checkpoint (torch.load with weights_only=True cannot read it: not a "
                             "torch file, or one holding objects other than tensors and plain data)") from exc
    except Exception as exc:  # torch raises many types for a corrupt/foreign file
        first = (str(exc).strip().splitlines() or [""])[0][:200]
        raise BrrtInputError(f"{path}: not a readable checkpoint ({type(exc).__name__}: {first})") from exc
    if not isinstance(payload, dict) or not {"model_type", "model_config", "state_dict"} <= set(payload):
        raise BrrtInputError(f"{path}: not a brrt checkpoint (expected keys model_type, model_config, state_dict)")
    if payload.get("format", CHECKPOINT_FORMAT) != CHECKPOINT_FORMAT:
        raise BrrtInputError(f"{path}: checkpoint format {payload.get('format')!r} is not supported")
    model_type = payload["model_type"]
    if model_type not in MODEL_TYPES:
        raise BrrtInputError(f"{path}: unknown model_type {model_type!r} (known: {sorted(MODEL_TYPES)})")
    cls, config_cls = MODEL_TYPES[model_type]
    try:
        config = from_mapping(config_cls, payload["model_config"], "model_config")
    except BrrtInputError as exc:
        raise BrrtInputError(f"{path}: {exc}") from exc
    model = cls(config)
    try:
        model.load_state_dict(payload["state_dict"], strict=True)
    except (RuntimeError, TypeError, AttributeError) as exc:
        raise BrrtInputError(f"{path}: weights do not match the stored {model_type} config ({exc})") from exc
    model.eval()
    extra = payload.get("extra") or {}
    if not isinstance(extra, dict):
        raise BrrtInputError(f"{path}: 'extra' must be a dict, got {type(extra).__name__}")
    return model, config, extra
