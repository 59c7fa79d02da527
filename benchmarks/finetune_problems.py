"""More training data for the same kind of labels: more problems per scene, or more scenes? The fine-tune's ratio.

    .venv/bin/python benchmarks/finetune_problems.py [--extra 5,15] [--scenes 162,486] [--runs 4] [--seeds 2]
    # after `dvc repro finetune`

The stage draws 5 problems in each of its 162 training scenes and labels each with 16 expert runs.
``finetune_scaling.py`` showed that labels of more than 4 runs do not help the fit, and that the ratio falls by
about 0.05 per doubling of the training scenes up to the stage's 162 (an extrapolation beyond that). This
benchmark measures the two ways to more data beyond the stage's set, with the stage's own split and settings,
leaving its training problems, its validation and test problems and their 16-run labels as they are:

* *more problems per scene*: for every scene of the stage's training split it draws ``max(--extra)`` new problems
  by ``synth_scenes``' rules (``sample_problems`` with ``require_passage``, IK-reachable ends, start and goal clear
  of the scene's sensed octree by the tool radius plus the default margin), from a seed stream of its own;
* *more scenes*: ``max(--scenes)`` new training scenes made by ``synth_scenes``' own code and settings with
  another ``scene.train_seed`` (``NEW_SCENES_SEED``), 5 problems each; a row takes the first k (families balanced);
* every new problem is labelled by the stage's expert (``label_expert``'s settings and reach map) with ``--runs``
  runs, the medoid run's labels (``label_shortcut.label_runs``);
* each row fits the stage's frozen-feature head (``conf/finetune/default.yaml``, no ablations) on the stage's
  training problems plus the row's new ones, ``--seeds`` fits (the new layers' seed), and tests it on the stage's
  test split against the stage's labels.

New problems, scenes and labels are cached under ``data/benchmarks/finetune_problems/`` (a rerun resumes), and so
is each fit. Writes ``reports/finetune_problems.{json,md}`` and ``reports/figures/finetune_problems.png``; nothing
is asserted. About 35 min on 2 cores from nothing (most of it synthesizing the new scenes).
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import sys
import time
import warnings
import zlib
from pathlib import Path
from typing import Any, Callable

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))
sys.path.insert(0, str(ROOT / "benchmarks"))

from brrt.atomic import atomic_write_text  # noqa: E402

import _portable  # noqa: E402
from label_shortcut import _label_all  # noqa: E402

STREAM = 7331  # the new problems' seed stream (synth_scenes uses its train_seed / eval_seed streams)
NEW_SCENES_SEED = 11  # scene.train_seed of the new training scenes (the stage's: 1 for training, 2 for evaluation)
CACHED_SCENES = 486  # the default --scenes' largest: the new scenes that finetune_combined.py and finetune_geodesic.py
# read from this benchmark's cache, taking the first k of them (another largest --scenes here remakes the cache)


def synth_settings(params: dict) -> Any:
    """``synth_scenes``' settings from ``params.yaml``."""
    from brrt.synthesis import SynthSettings

    return SynthSettings.from_config(params)


def draw_problems(job: dict) -> list[dict]:
    """``job["n"]`` new problems in one scene, by ``synth_scenes``' rules (runs in a worker process)."""
    from types import SimpleNamespace

    from brrt.geometry.scene_io import load_scene
    from brrt.planning.collision import SceneChecker
    from brrt.scenes.problems import ProblemSamplingWarning, sample_problems
    from brrt.synthesis import _context, _sensed_valid

    settings = job["settings"]
    ctx = _context(settings)
    scene_dir = Path(job["scene_dir"])
    scene = load_scene(scene_dir / "scene.json")
    checker = SceneChecker(scene, settings.robot.tool_radius)
    sensed = SimpleNamespace(octree=scene_dir / "octree.bt")  # what _sensed_valid reads of a SensedScene
    rng = np.random.default_rng([settings.seed, STREAM, zlib.crc32(job["scene"].encode())])
    out: list[Any] = []
    for _ in range(4):  # a few rounds, as synth_scenes tops up the problems its sensed octree rejects
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ProblemSamplingWarning)
            more = sample_problems(
                scene, job["n"] - len(out), rng, checker=checker, reachable=ctx["reachable"],
                tool_radius=settings.robot.tool_radius, min_distance=settings.scene.min_distance,
                max_tries=settings.scene.max_tries, scene_id=job["scene"], require_passage=True,
            )  # fmt: skip
        out += _sensed_valid(more, sensed, settings, {"sensed_endpoints": 0})
        if len(out) >= job["n"]:
            break
    return [{"id": f"{job['scene']}-x{k:03d}", "scene": job["scene"], "family": job["family"],
             "start": [float(v) for v in p.start], "goal": [float(v) for v in p.goal]}
            for k, p in enumerate(out[: job["n"]])]  # fmt: skip


def new_problems(scenes: list[tuple[str, str]], n: int, params: dict, data: Path, cache: Path,
                 workers: int) -> dict[str, list[dict]]:  # fmt: skip
    """scene id -> its ``n`` new problems, fewer where the scene gives no more (cached in ``cache``: scene id ->
    the number asked for and the problems; redrawn when ``n`` grows)."""
    from brrt.parallel import process_pool
    from brrt.progress import progress_bar

    done = json.loads(cache.read_text()) if cache.is_file() else {}
    settings = synth_settings(params)
    todo = [{"scene": sc, "family": fam, "n": n, "settings": settings,
             "scene_dir": str(data / "synth_scenes" / "scenes" / sc)}
            for sc, fam in scenes if sc not in done or done[sc]["n"] < n]  # fmt: skip
    if todo:
        with process_pool(workers) as pool, \
                progress_bar(len(todo), "new problems", "scene") as bar:  # fmt: skip
            for job, probs in zip(todo, pool.map(draw_problems, todo)):
                done[job["scene"]] = {"n": n, "problems": probs}
                bar.update(1)
        cache.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_text(cache, json.dumps(done, indent=1, sort_keys=True) + "\n")
    return {sc: done[sc]["problems"][:n] for sc, _ in scenes}


def augmented(ds: Any, problems: list[dict], rec: dict[str, dict], spec: Any,
              new_grids: dict[str, np.ndarray] | None = None) -> tuple[Any, list[dict]]:  # fmt: skip
    """``ds`` with the labelled new problems appended; returns it and the problems that got labels (a problem that
    no run solved is left out, as the stage leaves it out). A problem's ``key_scene`` (default its ``scene``)
    names its scene in the dataset; a scene of ``ds`` keeps its grid row, the others take theirs from ``new_grids``
    (appended)."""
    from brrt.labelling.dataset import LabelEntry, build_label_dataset

    new_grids = new_grids or {}
    grids = ds.grids
    row = {str(sc): i for i, sc in enumerate(ds.scene_ids)}
    entries, kept = [], []
    for p in problems:
        r = rec[p["id"]]
        if r["raw"] is None:
            continue
        lab = np.asarray(r["raw"], dtype=float)
        chosen = next(x for x in r["runs"]["raw"] if np.allclose(x["labels"], lab))
        entries.append(LabelEntry(problem_id=p["id"], scene_id=p.get("key_scene", p["scene"]),
                                  family=p["family"], start=p["start"], goal=p["goal"], labels=lab,
                                  label_clearance=np.asarray(chosen["clearance"]),
                                  path_length=float(chosen["path_length"]), tree_size=0))  # fmt: skip
        kept.append(p)
    used = {e.scene_id for e in entries}
    x = build_label_dataset(entries, {sc: (ds.grids[row[sc]] if sc in row else new_grids[sc]) for sc in used},
                            spec, ds.n_labels)  # fmt: skip
    assert np.allclose(x.frame.normalize(np.zeros(3)), ds.frame.normalize(np.zeros(3)))
    added = [str(sc) for sc in x.scene_ids if str(sc) not in row]
    for sc in added:
        row[sc] = len(row)
    if added:
        grids = np.concatenate([ds.grids, np.stack([new_grids[sc] for sc in added]).astype(ds.grids.dtype)])
    gi = np.array([row[str(x.scene_ids[j])] for j in x.grid_index], dtype=ds.grid_index.dtype)
    def cat(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        return np.concatenate([a, b if a.dtype.kind == "U" else b.astype(a.dtype)])  # ids: the longer width

    out = dataclasses.replace(
        ds, grids=grids, scene_ids=np.concatenate([ds.scene_ids, np.array(added, dtype=str)]),
        grid_index=cat(ds.grid_index, gi), inputs=cat(ds.inputs, x.inputs), targets=cat(ds.targets, x.targets),
        problem_ids=cat(ds.problem_ids, x.problem_ids), families=cat(ds.families, x.families),
        label_clearance=cat(ds.label_clearance, x.label_clearance), path_length=cat(ds.path_length, x.path_length),
        tree_size=cat(ds.tree_size, x.tree_size),
    )  # fmt: skip
    return out, kept


def new_scenes(n_scenes: int, params: dict, data: Path, work: Path, workers: int) -> tuple[Path, list[dict], float]:
    """``n_scenes`` new training scenes by ``synth_scenes``' own code and settings with another ``train_seed``
    (``NEW_SCENES_SEED``), into ``work/root/synth_scenes`` (made once; remade when the settings change). Returns
    the data root to label them from (with the stage's reach map linked in), their problems, and the seconds the
    synthesis took now (0 when it was already there)."""
    from brrt.synthesis import synthesize

    s = synth_settings(params)
    if NEW_SCENES_SEED in (s.scene.train_seed, s.scene.eval_seed):
        raise SystemExit(f"NEW_SCENES_SEED {NEW_SCENES_SEED} is one of the stage's seed streams")
    # one evaluation problem per family: synth_scenes needs at least one; they are not used
    scene = dataclasses.replace(s.scene, n_train=n_scenes * s.scene.problems_per_scene, n_eval_per_family=1,
                                train_seed=NEW_SCENES_SEED)  # fmt: skip
    s = dataclasses.replace(s, scene=scene)
    root = work / "root"
    synth, stamp = root / "synth_scenes", root / "settings.json"
    key = json.dumps(dataclasses.asdict(s), sort_keys=True, default=str)
    t0 = time.perf_counter()
    if not (synth / "problems.json").is_file() or not stamp.is_file() or stamp.read_text() != key:
        root.mkdir(parents=True, exist_ok=True)
        synthesize(s, synth, report_path=root / "scenes.json", figures_dir=None, workers=workers)
        atomic_write_text(stamp, key)
    t_synth = time.perf_counter() - t0
    link = root / "reachability"
    if not link.exists():
        link.symlink_to((data / "reachability").resolve(), target_is_directory=True)
    doc = _portable.read_output(synth / "problems.json", "train", remedy=f"delete {root} to synthesize it again")
    return root, doc["train"], t_synth


def scene_lever(n_scenes: int, params: dict, data: Path, work: Path, runs: int, workers: int
                ) -> tuple[list[dict], dict[str, np.ndarray], list[str], dict[str, dict], float, float]:  # fmt: skip
    """The new training scenes (:func:`new_scenes`) labelled by the stage's expert with ``runs`` runs (cached in
    ``work``). Their problem ids and scene names repeat the stage's (the same ``synth_scenes`` naming), so both
    are tagged ``s<NEW_SCENES_SEED>:``, the scene as the problem's ``key_scene``. Returns the problems, the grids
    by tagged scene, the scene names in an order that keeps the families balanced in every prefix (index first,
    then family), the labels by tagged problem id, and the seconds of synthesis and labelling."""
    from brrt.geometry.voxel_grid import load_grid

    root, sp, synth_s = new_scenes(n_scenes, params, data, work, workers)
    tag = f"s{NEW_SCENES_SEED}:"
    scene_problems = [{**p, "id": tag + p["id"], "key_scene": tag + p["scene"]} for p in sp]
    scene_order = sorted({p["scene"] for p in sp}, key=lambda sc: (int(sc.rsplit("-", 1)[1]), sc))
    grids = {tag + sc: load_grid(root / "synth_scenes" / "scenes" / sc)[0] for sc in scene_order}
    t0 = time.perf_counter()
    le = dict(params["label_expert"], runs_per_problem=runs)
    rec = _label_all(sp, {**params, "label_expert": le}, root, work / f"labels_scenes_runs{runs}.jsonl", workers,
                     extra={"kinds": ["raw"]}, desc="new scenes' labels")  # fmt: skip
    label_s = time.perf_counter() - t0
    return scene_problems, grids, scene_order, {tag + k: v for k, v in rec.items()}, synth_s, label_s


def stage_context(data: Path) -> tuple[dict, Any, Any, Any, Any, Any]:
    """What a fit of the stage's head needs: ``params.yaml``, the stage's fine-tune settings
    (``conf/finetune/default.yaml``, no ablations), its training label dataset, the grid spec, the pretrained
    VoxNet (in eval mode) and the stage's split."""
    from brrt.config import from_mapping
    from brrt.geometry.voxel_grid import GridSpec
    from brrt.labelling.dataset import load_label_dataset
    from brrt.learning.checkpoint import load_checkpoint
    from brrt.manifest import read_manifest
    from brrt.learning.finetune import FinetuneSettings, scene_split

    params = yaml.safe_load((ROOT / "params.yaml").read_text())
    conf = yaml.safe_load((ROOT / "conf" / "finetune" / "default.yaml").read_text())
    s = dataclasses.replace(from_mapping(FinetuneSettings, conf, "finetune"), ablations=False)
    ds = load_label_dataset(data / "labels" / "train")
    spec = GridSpec.from_dict(read_manifest(data / "synth_scenes", require=("grid",))["grid"])
    voxnet, _, _ = load_checkpoint(data / "pretrain" / "voxnet.pt")
    voxnet.eval()
    return params, s, ds, spec, voxnet, scene_split(ds, s.test_fraction, s.val_fraction, s.seed)


def scene_rows(big: Any, kept: list[dict], order: list[str], k: int) -> list[int]:
    """The rows of ``big`` (from :func:`augmented`) of the new scenes' problems among the first ``k`` scenes of
    ``order`` (:func:`scene_lever`'s)."""
    rank = {sc: j for j, sc in enumerate(order)}
    idx_of = {str(pid): i for i, pid in enumerate(big.problem_ids)}
    return [idx_of[p["id"]] for p in kept if "key_scene" in p and rank[p["scene"]] < k]


def with_cached_scenes(ds: Any, params: dict, data: Path, spec: Any, k: int, runs: int,
                       workers: int) -> tuple[Any, Callable[[int], np.ndarray]]:  # fmt: skip
    """``ds`` with the labelled problems of the first ``k`` of the :data:`CACHED_SCENES` new training scenes
    (:func:`scene_lever`'s, ``runs`` expert runs each, made and cached under ``data/benchmarks/finetune_problems``
    if not yet there) appended, and ``rows(j)``: the appended rows of the first ``j <= k`` of those scenes."""
    if not 1 <= k <= CACHED_SCENES:
        raise ValueError(f"new scenes: 1..{CACHED_SCENES} (finetune_problems.py's cached ones), not {k}")
    sp, grids, order, rec, _, _ = scene_lever(CACHED_SCENES, params, data, data / "benchmarks" / "finetune_problems",
                                              runs, workers)  # fmt: skip
    first = set(order[:k])
    big, kept = augmented(ds, [p for p in sp if p["scene"] in first], rec, spec, grids)
    return big, lambda j: np.asarray(scene_rows(big, kept, order, min(j, k)), dtype=int)


def train_key(big: Any, train: np.ndarray, *extra: bytes) -> str:
    """A fit's cache key: what it trains on (the rows' problem ids and targets) and ``extra``."""
    h = hashlib.sha256("\n".join(str(big.problem_ids[i]) for i in train).encode())
    h.update(np.ascontiguousarray(big.targets[train]).tobytes())
    for e in extra:
        h.update(e)
    return h.hexdigest()[:16]


def fit_frozen(big: Any, voxnet: Any, s: Any, train: np.ndarray, split: Any, seed: int) -> tuple[np.ndarray, dict]:
    """The stage's frozen-feature fit (settings ``s``, the new layers' ``seed``) on rows ``train`` of ``big``,
    early stopping on ``split.val``; its predictions for ``split.test`` in metres, (n, k, 3), and a record
    (``epochs_run``, ``fit_s``)."""
    from brrt.learning.finetune import SceneSplit, _train_one, predict_normalized

    t0 = time.perf_counter()
    model, hist = _train_one("frozen", big, voxnet, dataclasses.replace(s, seed=seed),
                             SceneSplit(train, split.val, split.test), s.epochs, s.patience,
                             progress=False)  # fmt: skip
    pred = big.denormalize(predict_normalized(model, big, split.test)).reshape(len(split.test), -1, 3)
    return pred, {"epochs_run": int(hist["epochs_run"]), "fit_s": time.perf_counter() - t0}


def _law(f: dict, n: Any) -> Any:
    """A power law of ``finetune_scaling.power_law_n`` at ``n`` training problems."""
    return f["floor"] + f["a"] * np.asarray(n, dtype=float) ** -f["b"]


def _plot(rows: list[dict], target: float, path: Path, laws: dict | None = None) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.5, 4.2))
    for lever, style, lab in (("problems", "o-", "more problems per training scene"),
                              ("scenes", "s-", "more training scenes (5 problems each)")):  # fmt: skip
        rr = [r for r in rows if r["lever"] in (lever, "stage")]
        n = np.array([r["n_train"] for r in rr], float)
        y = np.array([r["ratio"] for r in rr])
        lo = np.array([r["ratio_range"][0] for r in rr])
        hi = np.array([r["ratio_range"][1] for r in rr])
        ax.errorbar(n, y, yerr=[y - lo, hi - y], fmt=style, capsize=3, label=lab)
    xs = np.geomspace(min(r["n_train"] for r in rows), max(r["n_train"] for r in rows), 50)
    for name, f in (laws or {}).items():
        if f:
            ax.plot(xs, _law(f, xs), ":", lw=1, label=f"finetune_scaling's power law ({name})")
    ax.axhline(target, color="tab:red", lw=1, label=f"target {target}")
    ax.set_xscale("log")
    ax.set_xlabel("training problems")
    ax.set_ylabel("test error / segment_even (the stage's test split)")
    ax.set_title("more data for the stage's fit (mean and range of the fits)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    _portable.save_figure(fig, path, dpi=120)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    from brrt.learning.finetune import _baselines
    from brrt.learning.metrics import even_fractions, matched_error, segment_baseline

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", type=Path, default=ROOT / "data", help="the pipeline's data folder (default data/)")
    ap.add_argument("--out", type=Path, default=ROOT / "reports",
                    help="folder for the report (default reports/, where the committed one is replaced)")
    ap.add_argument("--extra", default="5,15", help="new problems per training scene, one row each ('' skips)")
    ap.add_argument("--scenes", default="162,486", help="new training scenes, one row each ('' skips)")
    ap.add_argument("--runs", type=_portable.at_least(1), default=4, help="expert runs per new problem (default 4)")
    ap.add_argument("--seeds", type=_portable.at_least(1), default=2,
                    help="fits per row (new layers' seeds; default 2)")
    ap.add_argument("--workers", type=_portable.at_least(1), default=2,
                    help="processes for synthesis and labelling (default 2)")
    a = ap.parse_args(argv)
    extras = sorted(set(_portable.number_list(ap, a.extra, "--extra")))
    scene_counts = sorted(set(_portable.number_list(ap, a.scenes, "--scenes")))
    for option, values, text in (("--extra", extras, a.extra), ("--scenes", scene_counts, a.scenes)):
        if any(v < 1 for v in values):
            ap.error(f"{option}: positive integers, got {text!r}")
    params, s, ds, spec, voxnet, split = stage_context(a.data)
    seg = _baselines(ds, split.train, split.test)["segment_even"]
    fam_of = {str(ds.scene_ids[ds.grid_index[i]]): str(ds.families[i]) for i in range(len(ds))}
    train_scenes = sorted({str(ds.scene_ids[ds.grid_index[i]]) for i in split.train})
    le = dict(params["label_expert"], runs_per_problem=a.runs)
    work = a.data / "benchmarks" / "finetune_problems"
    wall: dict[str, float] = {}

    # -- lever 1: more problems in the stage's training scenes ------------------------------------------------------
    problems, drawn = [], {}
    if extras:
        t0 = time.perf_counter()
        drawn = new_problems([(sc, fam_of[sc]) for sc in train_scenes], extras[-1], params, a.data,
                             work / "problems.json", a.workers)  # fmt: skip
        wall["draw"] = time.perf_counter() - t0
        problems = [p for sc in train_scenes for p in drawn[sc]]
    short = {sc: len(p) for sc, p in drawn.items() if len(p) < (extras[-1] if extras else 0)}
    t0 = time.perf_counter()
    rec = _label_all(problems, {**params, "label_expert": le}, a.data, work / f"labels_runs{a.runs}.jsonl",
                     a.workers, extra={"kinds": ["raw"]}, desc="new labels") if problems else {}  # fmt: skip
    wall["label_problems"] = time.perf_counter() - t0

    # -- lever 2: new training scenes ---------------------------------------------------------------------------------
    scene_problems, new_grids, scene_order = [], {}, []
    if scene_counts:
        scene_problems, new_grids, scene_order, rec_s, wall["synth_scenes"], wall["label_scenes"] = scene_lever(
            scene_counts[-1], params, a.data, work, a.runs, a.workers)  # fmt: skip
        rec.update(rec_s)
    big, kept = augmented(ds, problems + scene_problems, rec, spec, new_grids)
    idx_of = {str(pid): i for i, pid in enumerate(big.problem_ids)}
    rank = {p["id"]: k for sc in train_scenes for k, p in enumerate(drawn.get(sc, []))}

    plans: list[tuple[str, int, np.ndarray]] = [("stage", 0, split.train)]
    for e in extras:
        add = [idx_of[p["id"]] for p in kept if p["id"] in rank and rank[p["id"]] < e]
        plans.append(("problems", e, np.concatenate([split.train, np.asarray(add, dtype=int)])))
    for k in scene_counts:
        add = scene_rows(big, kept, scene_order, k)
        plans.append(("scenes", k, np.concatenate([split.train, np.asarray(add, dtype=int)])))

    fit_cache = work / "fits.jsonl"
    done = {}
    if fit_cache.is_file():
        done = {(r["key"], r["seed"]): r for r in map(json.loads, fit_cache.read_text().splitlines()) if r}
    test_fam = np.asarray(ds.families).astype(str)[split.test]
    fams = sorted(set(test_fam.tolist()))
    seg_each = matched_error(segment_baseline(ds.starts_goals_m()[split.test], even_fractions(ds.n_labels)),
                             ds.labels_m()[split.test])  # fmt: skip
    rows = []
    for lever, amount, train in plans:
        # a fit is keyed by what it trains on (problem ids and targets), so a rerun with other rows reuses it
        key = train_key(big, train)
        errs, fam_errs, epochs, secs = [], {f: [] for f in fams}, [], []
        for j in range(a.seeds):
            seed = s.seed + j
            r = done.get((key, seed))
            if r is None:
                pred, info = fit_frozen(big, voxnet, s, train, split, seed)
                each = matched_error(pred, ds.labels_m()[split.test])
                r = {"key": key, "seed": seed, "errors": each.tolist(), **info}
                fit_cache.parent.mkdir(parents=True, exist_ok=True)
                with fit_cache.open("a") as fh:
                    fh.write(json.dumps(r) + "\n")
                done[(key, seed)] = r
            each = np.asarray(r["errors"])
            errs.append(float(each.mean()))
            for f in fams:
                fam_errs[f].append(float(each[test_fam == f].mean() / seg_each[test_fam == f].mean()))
            epochs.append(r["epochs_run"])
            secs.append(r["fit_s"])
        n_scenes = len({int(big.grid_index[i]) for i in train})
        row = {"lever": lever, "amount": amount, "n_train": int(len(train)), "n_scenes": n_scenes,
               "per_scene": round(len(train) / n_scenes, 2), "test_error_m": float(np.mean(errs)),
               "ratio": float(np.mean(errs) / seg), "ratio_range": [float(min(errs) / seg), float(max(errs) / seg)],
               "ratio_by_family": {f: float(np.mean(v)) for f, v in fam_errs.items()}, "epochs_run": epochs,
               "fit_s": secs}  # fmt: skip
        rows.append(row)
        print(f"{lever} +{amount}: {row['n_train']} problems in {n_scenes} scenes, ratio {row['ratio']:.3f} "
              f"[{row['ratio_range'][0]:.3f}, {row['ratio_range'][1]:.3f}]", flush=True)  # fmt: skip

    # each step's seconds when it last did its work (a rerun from the caches takes about none)
    wall_path = work / "wall_s.json"
    wall_all = json.loads(wall_path.read_text()) if wall_path.is_file() else {}
    wall_all.update({k: v for k, v in wall.items() if v > 2.0 or k not in wall_all})
    atomic_write_text(wall_path, json.dumps(wall_all, indent=1, sort_keys=True) + "\n")
    wall = wall_all
    n_scene_kept = sum(1 for p in kept if "key_scene" in p)
    n_new = {"problems": len(kept) - n_scene_kept, "scenes": n_scene_kept}
    out = {"extra": extras, "scenes": scene_counts, "runs": a.runs, "seeds": a.seeds,
           "n_train_stage": int(len(split.train)), "n_val": int(len(split.val)), "n_test": int(len(split.test)),
           "train_scenes_stage": len(train_scenes), "segment_even_m": seg, "new_problems_drawn": len(problems),
           "new_scene_problems": len(scene_problems), "labelled": n_new, "scenes_short_of_problems": short,
           "new_scenes_train_seed": NEW_SCENES_SEED, "wall_s": wall, "rows": rows}  # fmt: skip
    # the power laws that finetune_scaling.py fitted to whole-scene subsets of the stage's set, checked here beyond it
    scaling = a.out / "finetune_scaling.json"
    laws: dict = json.loads(scaling.read_text()).get("power_law", {}) if scaling.is_file() else {}
    checks = [r for r in rows if r["lever"] == "scenes"]
    if checks and any(laws.values()):
        out["power_law_check"] = {name: [float(_law(f, r["n_train"])) for r in checks]
                                  for name, f in laws.items() if f}  # fmt: skip
    a.out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(a.out / "finetune_problems.json", json.dumps(out, indent=2, sort_keys=True) + "\n")
    R = int(params["label_expert"]["runs_per_problem"])
    lines = [
        f"# More training data for the stage's fit ({len(train_scenes)} training scenes, the stage's {len(split.val)} "
        f"validation and {len(split.test)} test problems)", "",
        f"Written by `benchmarks/finetune_problems.py --extra {a.extra} --scenes {a.scenes} --runs {a.runs} "
        f"--seeds {a.seeds}`: the stage's frozen-feature fit (`conf/finetune/default.yaml`) on its "
        f"{len(split.train)} training problems ({R}-run labels) plus new ones ({a.runs}-run labels, the stage's "
        f"expert otherwise), each row the mean of {a.seeds} fits, the range in brackets. Ratio: test error over "
        f"`segment_even`'s ({seg:.4f} m) on the stage's test labels, by family on the right. Figure: "
        "`reports/figures/finetune_problems.png`.", "",
        f"* *More problems per scene*: up to {extras[-1] if extras else 0} new problems in each training scene by "
        f"`synth_scenes`' rules ({len(problems)} drawn, {n_new['problems']} solved by at least one run).",
        f"* *More scenes*: {len(scene_order)} new training scenes by `synth_scenes`' code and settings with "
        f"`train_seed` {NEW_SCENES_SEED} ({len(scene_problems)} problems, {n_new['scenes']} solved), the first k "
        "of them (families balanced).", "",
        "Seconds on 2 cores, when each step last ran (the caches then make a rerun take seconds): "
        + ", ".join(f"{k} {v:.0f}" for k, v in wall.items()) + "; each fit's are in the JSON.", "",
        "| lever | added | training problems | scenes | per scene | test error (m) | / segment_even | "
        + " | ".join(fams) + " |",
        "|---|---:|---:|---:|---:|---:|---:|" + "---:|" * len(fams),
    ]  # fmt: skip
    for r in rows:
        lines.append(f"| {r['lever']} | {r['amount']} | {r['n_train']} | {r['n_scenes']} | {r['per_scene']:g} | "
                     f"{r['test_error_m']:.4f} | {r['ratio']:.3f} [{r['ratio_range'][0]:.3f}, "
                     f"{r['ratio_range'][1]:.3f}] | " + " | ".join(f"{r['ratio_by_family'][f]:.2f}" for f in fams)
                     + " |")  # fmt: skip
    if short:
        by_fam: dict[str, int] = {}
        for sc in short:
            by_fam[fam_of[sc]] = by_fam.get(fam_of[sc], 0) + 1
        lines += ["", f"Scenes that gave fewer than {extras[-1]} new problems in `synth_scenes`' tries: {len(short)} "
                  f"({', '.join(f'{f} {n}' for f, n in sorted(by_fam.items()))}; at least {min(short.values())}; "
                  "listed in the JSON)."]  # fmt: skip
    if "power_law_check" in out:
        lines += ["", "`finetune_scaling.py`'s power laws (fitted on whole-scene subsets of the stage's training set, "
                  "`reports/finetune_scaling.json`) against the new scenes' rows:", ""]  # fmt: skip
        for name, pred in out["power_law_check"].items():
            lines.append(f"* {name}: predicted " + ", ".join(f"{v:.3f} at {r['n_train']}" for v, r in zip(pred, checks))
                         + "; measured " + ", ".join(f"{r['ratio']:.3f}" for r in checks))  # fmt: skip
    _plot(rows, 0.5, a.out / "figures" / "finetune_problems.png", laws)
    atomic_write_text(a.out / "finetune_problems.md", "\n".join(lines) + "\n")
    return 0


if __name__ == "__main__":
    import _portable  # the stages' AVX2 kernels: the committed draw's figures on every machine

    _portable.ensure()
    with _portable.one_line_errors():
        raise SystemExit(main())
