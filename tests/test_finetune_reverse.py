"""benchmarks/finetune_reverse.py: a reversed problem swaps start and goal and reverses its labels, its problem
frame is the forward one turned half a turn about z, and test-time reversal puts predictions back in order."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch
from torch.utils.data import TensorDataset

from brrt.learning.finetune import reverse_problems


@pytest.fixture(scope="module")
def fr(benchmark_module):
    return benchmark_module("finetune_reverse")


def _problems(n: int = 5, k: int = 3) -> TensorDataset:
    g = torch.Generator().manual_seed(0)
    return TensorDataset(torch.rand(n, 1, 4, 4, 4, generator=g), torch.rand(n, 6, generator=g) - 0.5,
                         torch.rand(n, 3 * k, generator=g) - 0.5)  # fmt: skip


def test_unreverse_undoes_the_label_order_of_a_reversed_problem(fr):
    # so a perfect predictor's TTA is the forward labels
    td = _problems()
    r = reverse_problems(td)
    assert np.array_equal(fr.unreverse(r.tensors[2].numpy(), 3), td.tensors[2].numpy())
    assert not np.array_equal(r.tensors[2].numpy(), td.tensors[2].numpy())


def test_the_reversed_problem_frame_is_a_half_turn_about_z(fr):
    from brrt.learning.voxnet import problem_frame

    x = _problems(8).tensors[1]
    x[:, 5] = x[:, 2] + 0.1  # no start-goal direction near vertical
    o, rot = problem_frame(x)
    o_r, rot_r = problem_frame(reverse_problems(TensorDataset(torch.zeros(8, 1), x, torch.zeros(8, 9))).tensors[1])
    assert torch.allclose(o, o_r)
    half_turn = torch.diag(torch.tensor([-1.0, -1.0, 1.0]))
    assert torch.allclose(rot_r, rot @ half_turn, atol=1e-6)


def test_a_reversal_symmetric_predictor_gains_nothing_from_tta(fr):
    # the stage's dense head with the segment offset and its last layer zeroed predicts the 1/4, 1/2, 3/4 points
    # of the start-goal segment: symmetric under reversal, so its TTA equals its forward prediction
    from brrt.learning.finetune import build_model, predict_normalized
    from brrt.learning.voxnet import VoxNet

    s = dataclasses.replace(fr.settings("dense"), output_offset="segment")
    model = build_model("frozen", VoxNet(), s, n_outputs=9, seed=0)
    last = [m for m in model.modules() if isinstance(m, torch.nn.Linear)][-1]
    with torch.no_grad():
        last.weight.zero_()
        last.bias.zero_()
    g = torch.Generator().manual_seed(1)
    td = TensorDataset(torch.rand(4, 1, 32, 32, 32, generator=g), 0.4 * (torch.rand(4, 6, generator=g) - 0.5),
                       torch.zeros(4, 9))  # fmt: skip
    fwd = predict_normalized(model, td)
    back = fr.unreverse(predict_normalized(model, reverse_problems(td)), 3)
    s_, g_ = td.tensors[1][:, :3].double().numpy(), td.tensors[1][:, 3:].double().numpy()
    expect = np.concatenate([s_ + f * (g_ - s_) for f in (0.25, 0.5, 0.75)], axis=1)
    assert np.allclose(fwd, expect, atol=1e-5)
    assert np.allclose(back, fwd, atol=1e-5)


def test_the_report_has_a_row_per_training_set_and_scoring(fr):
    fams = ["all", "narrow_circular"]
    cell = {g: [0.7, 0.6, 0.8] for g in fams}
    summary = {name: {"best_val_loss": 0.0125, "reversal_gap_m": 0.1, "forward": cell, "tta": cell}
               for name in ("forward only", "+ reversed")}  # fmt: skip
    out = {"head": "dense", "seeds": 3, "n_train": 810, "n_val": 90, "n_test": 100, "segment_even_m": 0.2168,
           "families": fams, "sets": ["forward only", "+ reversed"],
           "n_test_by_family": {"all": 100, "narrow_circular": 35},
           "summary": summary,
           "expert": {"runs": 16, "seed": 1000, "planning_time_s": 300.0,
                      "medoid_of_1": {"n_both_solved": 90, "forward": 0.606, "reversed": 0.784},
                      "medoid_of_16": {"n_both_solved": 100, "forward": 0.375, "reversed": 0.536}}}  # fmt: skip
    md = "\n".join(fr.render(out))
    assert "--seeds 3 --head dense --expert-runs 16" in md
    assert md.count("| forward only |") == 2 and md.count("| + reversed |") == 2
    assert md.index("| forward only |") < md.index("| + reversed |")  # the order of the training sets, not sorted
    assert "| + reversed | + TTA | 0.01250 | 0.100 | 0.700 [0.600, 0.800] | 0.700 [0.600, 0.800] |" in md
    assert "| 16 | 100 | 0.375 | 0.536 |" in md and "narrow_circular (35)" in md
    assert "expert runs" not in "\n".join(fr.render({**out, "expert": None}))


def test_settings_are_the_conf_groups(fr):
    import yaml

    dense, heat = fr.settings("dense"), fr.settings("heatmap")
    over = yaml.safe_load((fr.ROOT / "conf" / "finetune" / "heatmap.yaml").read_text())
    assert dense.head == "dense" and heat.head == "heatmap" and not dense.ablations and not heat.ablations
    assert heat.weight_decay == over["weight_decay"] and heat.epochs == over["epochs"]
    assert heat.mirror_augment is over["mirror_augment"] and heat.lr == dense.lr  # the rest from default.yaml
