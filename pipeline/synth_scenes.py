"""Stage `synth_scenes`: scenes of the paper's families, planning problems, sensed clouds, grids, octrees.

    python pipeline/synth_scenes.py                      # as `dvc repro synth_scenes` runs it
    python pipeline/synth_scenes.py scene.n_train=10     # Hydra overrides over params.yaml

Writes data/synth_scenes/ (see README) and reports/scenes.json + reports/figures/synth_scenes/*.png.
"""

from __future__ import annotations

from pathlib import Path

from brrt.synthesis import SynthSettings, synthesize

try:
    from _stage import stage_main
except ImportError:  # imported as pipeline.synth_scenes (tests)
    from pipeline._stage import stage_main


def run(cfg: dict, repo: Path) -> None:
    settings = SynthSettings.from_config(cfg)
    synthesize(
        settings,
        out_dir=repo / cfg["paths"]["data"] / "synth_scenes",
        report_path=repo / cfg["paths"]["reports"] / "scenes.json",
        figures_dir=repo / cfg["paths"]["reports"] / "figures" / "synth_scenes",
        workers=int(cfg.get("workers", 2)),
    )


if __name__ == "__main__":
    stage_main(run, "synth_scenes")
