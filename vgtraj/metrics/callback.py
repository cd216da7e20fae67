"""Scene-statistics evaluation during training: every N iterations, G_ema clips vs cached real statistics.

Generates ``num_clips`` clips of ``seconds`` with the module's ``G_ema`` (through
``vgtraj.training.generate``, so they match ``vgtraj generate``), runs the extraction, and logs the
divergences (``eval/<feature>/jsd`` ...), the three paper figures and the binned PDFs to every logger
(images and tables only to W&B loggers). Real statistics are computed once per fit and kept in memory.
Runs on global rank zero only; the other ranks wait at nothing (no collective ops are issued).
"""

from __future__ import annotations

import logging
from pathlib import Path

import lightning as L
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
    ):
        self.real, self.every, self.num_clips, self.seconds = real, every, num_clips, seconds
        self.max_real_clips, self.config_path = max_real_clips, config
        self.seed, self.save_dir = seed, save_dir
        self._real = None

    def on_train_batch_end(self, trainer, pl_module, outputs, batch, batch_idx):
        step = trainer.global_step
        if self.every <= 0 or step == 0 or step % self.every or not trainer.is_global_zero:
            return
        try:
            self.evaluate(trainer, pl_module)
        except VgtrajError as exc:  # e.g. nothing extractable yet: training goes on, the reason is logged
            log.warning("iteration %d: scene-stats evaluation skipped: %s", step, exc)

    def _real_side(self, trainer, params):
        if self._real is None:
            from itertools import islice

            from vgtraj.metrics.evaluate import side_from_clips
            from vgtraj.shards import iter_clips

            specs = self.real or getattr(trainer.datamodule, "shard_paths", None)
            if not specs:
                raise VgtrajError(
                    "SceneStatsEval needs real= shards (the data module exposes no shard_paths)"
                )
            specs = [specs] if isinstance(specs, str) else list(specs)
            clips = islice(iter_clips(specs), self.max_real_clips)
            self._real = side_from_clips(clips, "real", params, [str(s) for s in specs], 0, progress=False)
        return self._real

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

    @torch.no_grad()
    def evaluate(self, trainer, pl_module) -> dict:
        import matplotlib.pyplot as plt

        from vgtraj.metrics.divergence import load_config
        from vgtraj.metrics.evaluate import score, side_from_clips, wandb_payload
        from vgtraj.metrics.scene_stats import StatsParams
        from vgtraj.report.plots import eval_figures

        config = load_config(self.config_path)
        params = StatsParams.from_config(config)
        real = self._real_side(trainer, params)
        gen = side_from_clips(
            self.generated_clips(pl_module), "generated", params, ["G_ema"], 0, progress=False
        )
        result, pdfs = score(real, gen, config)
        step = trainer.global_step
        out = Path(self.save_dir or Path(trainer.default_root_dir) / "eval") / f"iter-{step:07d}"
        figures = eval_figures(pdfs, config, result, out)
        scalars = {
            f"eval/{n}/{k}": f[k]
            for n, f in result["features"].items()
            for k in ("jsd", "w1")
            if f[k] is not None
        }
        scalars.update({"eval/mean_jsd": result["mean_jsd"]} if result["mean_jsd"] is not None else {})
        for logger in trainer.loggers:
            experiment = getattr(logger, "experiment", None)
            if type(logger).__name__ == "WandbLogger" and experiment is not None:
                payload = wandb_payload(result, pdfs, figures)
                payload["trainer/global_step"] = step
                experiment.log(payload)
            else:
                logger.log_metrics(scalars, step=step)
        for fig in figures.values():
            plt.close(fig["fig"])
        log.info(
            "iteration %d: scene-stats mean JSD %s (floor %s), figures in %s",
            step,
            result["mean_jsd"],
            result["mean_jsd_floor"],
            out,
        )
        return result
