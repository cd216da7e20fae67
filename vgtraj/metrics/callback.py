"""Scene-statistics evaluation during training: every N iterations, G_ema clips vs cached real statistics.

Generates ``num_clips`` clips of ``seconds`` with the module's ``G_ema`` (through
``vgtraj.training.generate``, so they match ``vgtraj generate``) and logs to every logger (so to
``metrics.csv`` as well as W&B; images and tables only to W&B loggers):

* the structural read (``vgtraj.metrics.structure``) of the samples, ``eval/structure/<measure>``
  (agents per frame, ego present, lane share, diversity, ...), next to the real clips' values,
  ``eval/structure_real/<measure>``; it needs no tracks, so it moves from the first evaluations on;
* the divergences of the nine features (``eval/<feature>/jsd``, ``eval/mean_jsd``,
  ``eval/features_above_floor``; a feature the samples never show counts as JSD 1), the three
  paper figures and the binned PDFs;
* whether the run's D rewards agents (``eval/d_agents/erased_lower_share``, ``eval/d_agents/score_drop``):
  its scores of real windows with and without their agents (``agent_sensitivity`` of
  ``vgtraj.training.separability``), so a curve shows when D starts asking G for them.

Real statistics are computed once per fit and kept in memory. ``vgtraj report RUN_DIR`` plots every
``eval/*`` column of the run's metrics.csv against the iteration. Runs on global rank zero only; the
other ranks wait at nothing (no collective ops are issued).
"""

from __future__ import annotations

import logging
from pathlib import Path

import lightning as L
import numpy as np
import torch

from vgtraj.errors import VgtrajError

log = logging.getLogger(__name__)


class SceneStatsEval(L.Callback):
    """Scene statistics of G_ema clips against the real ones, every ``every`` iterations.

    Args:
        real: real shards (files, folders, globs); default: the data module's ``shard_paths``.
        every: evaluate every this many iterations (``trainer.global_step``); 0 disables.
        num_clips: generated clips per evaluation (the paper compares 80 generated with 120 real).
        seconds: length of each generated clip.
        max_real_clips: cap on real clips read for the cached statistics.
        config: evaluation config with the fixed bins (default ``conf/eval/default.yaml``).
        seed: base seed of the generated clips (the same clips at every evaluation, so curves are smooth).
        save_dir: where figures go (default ``<default_root_dir>/eval``).
        at_end: also evaluate when training ends (unless the last iteration was just evaluated).
        report: after each evaluation, rewrite ``<default_root_dir>/report.html`` (learning curves so far).
    """

    def __init__(
        self,
        real: str | list[str] | None = None,
        every: int = 2000,
        num_clips: int = 16,
        seconds: float = 15.0,
        max_real_clips: int = 120,
        config: str | None = None,
        seed: int = 777,
        save_dir: str | None = None,
        at_end: bool = True,
        report: bool = True,
    ):
        self.real, self.every, self.num_clips, self.seconds = real, every, num_clips, seconds
        self.max_real_clips, self.config_path = max_real_clips, config
        self.seed, self.save_dir, self.at_end, self.report = seed, save_dir, at_end, report
        self._real = None
        self._real_structure: dict | None = None
        self._windows: list = []  # real windows of D's length, for the D read (``_keeping_windows``)
        self._palette: dict | None = None
        self._last_step = -1

    def on_train_batch_end(self, trainer, pl_module, outputs, batch, batch_idx):
        step = trainer.global_step
        if self.every <= 0 or step == 0 or step % self.every or not trainer.is_global_zero:
            return
        self._run(trainer, pl_module)

    def on_train_end(self, trainer, pl_module):
        if self.at_end and self.every > 0 and trainer.is_global_zero and trainer.global_step != self._last_step:
            self._run(trainer, pl_module)

    def _run(self, trainer, pl_module):
        self._last_step = trainer.global_step
        try:
            self.evaluate(trainer, pl_module)
        except VgtrajError as exc:  # e.g. no real shards: training goes on, the reason is logged
            log.warning("iteration %d: scene-stats evaluation skipped: %s", trainer.global_step, exc)

    def _real_side(self, trainer, params):
        if self._real is None:
            from itertools import islice

            from vgtraj.metrics.evaluate import side_from_clips, side_structure
            from vgtraj.shards import iter_clips

            specs = self.real or getattr(trainer.datamodule, "shard_paths", None)
            if not specs:
                raise VgtrajError(
                    "SceneStatsEval needs real= shards (the data module exposes no shard_paths)"
                )
            specs = [specs] if isinstance(specs, str) else list(specs)
            clips = self._keeping_windows(islice(iter_clips(specs), self.max_real_clips),
                                          int(trainer.lightning_module.hparams.get("train_frames", 0)))
            self._real = side_from_clips(clips, "real", params, [str(s) for s in specs], 0, progress=False)
            self._real_structure = side_structure(self._real)
            self._real.structure_frames = []  # measured once; the frames need not stay in memory
        return self._real

    def _keeping_windows(self, clips, frames: int, keep: int = 32):
        """Pass ``clips`` through, keeping the first ``frames`` of the first ``keep`` long enough (D's input
        size) and their palette, for the D read (bounded memory: the clips themselves are not kept)."""
        self._windows, self._palette = [], None
        for clip in clips:
            palette = clip.meta.get("palette")
            if frames and len(self._windows) < keep and len(clip.frames) >= frames and isinstance(palette, dict):
                self._windows.append(clip.frames[:frames].copy())
                self._palette = self._palette or palette
            yield clip

    def _d_agents(self, pl_module) -> dict:
        """``eval/d_agents/*`` from the run's D on the kept real windows, or nothing when none show agents."""
        from vgtraj.training.separability import agent_sensitivity

        if len(self._windows) < 4 or self._palette is None:
            return {}
        try:
            read = agent_sensitivity(pl_module.D, np.stack(self._windows), self._palette, batch=16)
        except ValueError:  # fewer than two windows show an agent
            return {}
        return {"eval/d_agents/erased_lower_share": read["erased_lower_share"],
                "eval/d_agents/score_drop": round(read["d_real"] - read["d_real_agents_erased"], 4)}

    def generated_clips(self, pl_module) -> list:
        """``num_clips`` G_ema clips as Clip objects with the data's raster meta (for the extraction)."""
        from vgtraj.shards import Clip
        from vgtraj.training.generate import clip_meta, clip_seed, synthesize

        raster = dict(getattr(pl_module, "raster", None) or pl_module.hparams.get("raster") or {})
        num_frames = max(1, round(self.seconds * float(raster.get("fps", 10.0))))
        seeds = [clip_seed(self.seed, i) for i in range(self.num_clips)]
        was_training = pl_module.G_ema.training
        clips = []
        for start in range(0, len(seeds), 8):
            frames = synthesize(pl_module.G_ema, seeds[start : start + 8], num_frames, pl_module.device)
            for i, (s, f) in enumerate(zip(seeds[start : start + 8], frames), start):
                key = f"eval{i:04d}"
                meta = clip_meta(
                    {"raster": raster},
                    key,
                    num_frames,
                    s,
                    self.seed,
                    i,
                    "<training>",
                    {"iteration": int(pl_module.global_step)},
                )
                clips.append(Clip(key=key, frames=f, meta=meta))
        pl_module.G_ema.train(was_training)
        return clips

    @staticmethod
    def _write_report(trainer) -> None:
        """Flush the CSV logger (it buffers rows) and redraw the run's learning curves."""
        from vgtraj.report.html import write_training_report

        root = Path(trainer.default_root_dir)
        for logger in trainer.loggers:
            if type(logger).__name__.endswith("CSVLogger"):
                logger.save()
        if (root / "metrics.csv").is_file():
            try:
                write_training_report(root)
            except VgtrajError as exc:
                log.warning("report.html not written: %s", exc)

    @torch.no_grad()
    def evaluate(self, trainer, pl_module) -> dict:
        import matplotlib.pyplot as plt

        from vgtraj.metrics.divergence import load_config
        from vgtraj.metrics.evaluate import eval_scalars, score, side_from_clips, wandb_payload
        from vgtraj.metrics.scene_stats import StatsParams
        from vgtraj.report.plots import eval_figures

        config = load_config(self.config_path)
        params = StatsParams.from_config(config)
        real = self._real_side(trainer, params)
        gen = side_from_clips(self.generated_clips(pl_module), "generated", params, ["G_ema"], 0, progress=False)
        result, pdfs = score(real, gen, config, self._real_structure)
        structure, real_structure = result["structure"]["generated"], result["structure"]["real"]
        step = trainer.global_step
        out = Path(self.save_dir or Path(trainer.default_root_dir) / "eval") / f"iter-{step:07d}"
        figures = eval_figures(pdfs, config, result, out)
        scalars = eval_scalars(result)
        scalars.update(self._d_agents(pl_module))
        for logger in trainer.loggers:
            experiment = getattr(logger, "experiment", None)
            if type(logger).__name__ == "WandbLogger" and experiment is not None:
                payload = wandb_payload(result, pdfs, figures)
                payload.update(scalars)
                payload["trainer/global_step"] = step
                experiment.log(payload)
            else:
                logger.log_metrics(scalars, step=step)
        for fig in figures.values():
            plt.close(fig["fig"])
        if self.report:
            self._write_report(trainer)
        log.info(
            "iteration %d: scene-stats mean JSD %s (floor %s); agents/frame %.2f (real %s), ego %.2f, "
            "lanes %.2f, diversity %s; figures in %s",
            step,
            result["mean_jsd"],
            result["mean_jsd_floor"],
            structure["agents_per_frame"],
            None if real_structure is None else round(real_structure["agents_per_frame"], 2),
            structure["ego_present"],
            structure["lane_share"],
            None if structure["diversity"] is None else round(structure["diversity"], 2),
            out,
        )
        return result
