"""Expert bottleneck labels (:mod:`brrt.labelling.bottlenecks`) and the label dataset
(:mod:`brrt.labelling.dataset`)."""

from brrt.labelling.bottlenecks import (
    ExpertSettings,
    LabelResult,
    clearance_profile,
    label_problem,
    local_minima,
    select_bottleneck_indices,
    select_bottlenecks,
)
from brrt.labelling.dataset import (
    LabelDataset,
    LabelEntry,
    LabelFrame,
    build_label_dataset,
    load_label_dataset,
    save_label_dataset,
)

__all__ = [
    "ExpertSettings",
    "LabelDataset",
    "LabelEntry",
    "LabelFrame",
    "LabelResult",
    "build_label_dataset",
    "clearance_profile",
    "label_problem",
    "load_label_dataset",
    "local_minima",
    "save_label_dataset",
    "select_bottleneck_indices",
    "select_bottlenecks",
]
