"""`vgtraj train`, `vgtraj generate`, `vgtraj bench generate`, `vgtraj bench train`."""

from __future__ import annotations

import json
import os
import statistics
import time


def register(commands, bench) -> None:
    train = commands.add_parser(
        "train", add_help=False, help="train the video GAN: --config conf/train/PRESET.yaml [--key value ...] "
        "(LightningCLI; `vgtraj train --help` lists every option)")
    train.set_defaults(func=_train, accepts_extra=True)

    gen = commands.add_parser("generate", help="write G_ema clips of any length from a checkpoint as shards")
    gen.add_argument("--ckpt", required=True, help="checkpoint written by `vgtraj train` (e.g. .../last.ckpt)")
    gen.add_argument("--num", type=int, required=True, help="number of clips")
    gen.add_argument("--seconds", type=float, required=True, help="length of each clip in seconds (fps from training data)")
    gen.add_argument("--out", required=True, help="output folder (gets gen-NNNNNN.tar shards)")
    gen.add_argument("--seed", type=int, default=0, help="base seed; clip i depends only on (seed, i)")
    gen.add_argument("--batch", type=int, default=8, help="clips generated together")
    gen.add_argument("--per-shard", type=int, default=64, help="clips per shard file")
    gen.add_argument("--chunk-frames", type=int, default=256, help="frames synthesised per piece (bounds memory)")
    gen.add_argument("--decode", choices=("soft", "argmax"), default=None,
                     help="layered head: paint the clips soft or in each pixel's most likely layer (default: "
                          "the checkpoint's generator.head_decode)")
    _device_args(gen)
    gen.set_defaults(func=_generate)

    bgen = bench.add_parser("generate", help="ms per generated clip (JSON)")
    src = bgen.add_mutually_exclusive_group(required=True)
    src.add_argument("--ckpt", help="trained checkpoint")
    src.add_argument("--config", help="training preset YAML (random weights of that architecture)")
    bgen.add_argument("--seconds", type=float, default=15.0, help="clip length in seconds")
    bgen.add_argument("--runs", type=int, default=5, help="timed runs (median reported) after one warm-up")
    bgen.add_argument("--batch", type=int, default=1, help="clips per run")
    bgen.add_argument("--chunk-frames", type=int, default=256, help="frames synthesised per piece")
    _preset_args(bgen)
    bgen.set_defaults(func=_bench_generate)

    btrain = bench.add_parser("train", help="training throughput in clips/s on synthetic clips (JSON)")
    btrain.add_argument("--config", required=True, help="training preset YAML")
    btrain.add_argument("--steps", type=int, default=5, help="timed iterations")
    btrain.add_argument("--warmup", type=int, default=2, help="untimed iterations first")
    btrain.add_argument("--batch", type=int, default=None, help="override the preset's per-device batch")
    btrain.add_argument("--clip-frames", type=int, default=None, help="override data.clip_frames (gen_frames follows)")
    _preset_args(btrain)
    btrain.set_defaults(func=_bench_train)

    bcap = bench.add_parser(
        "capacity", help="can the preset's G memorise a few clips? supervised L2 fit, no D (JSON)",
        description="Fit G(z_i) -> clip_i by L2 for a few fixed clips through the preset's own Generator. "
        "ratio = loss / loss of the per-pixel mean; a preset is worth GAN time only if ratio <= 0.5.")
    bcap.add_argument("--config", required=True, help="training preset YAML or name (conf/train/NAME.yaml)")
    bcap.add_argument("--clips", type=int, default=4, help="clips to memorise")
    bcap.add_argument("--steps", type=int, default=300, help="Adam steps")
    bcap.add_argument("--shards", default=None, help="take the first clips of these shards (default: toy traffic)")
    bcap.add_argument("--raster", default="paper", help="raster preset of the toy traffic clips (without --shards)")
    bcap.add_argument("--frames", type=int, default=None, help="frames per clip (default: the preset's data.clip_frames)")
    bcap.add_argument("--lr", type=float, default=None, help="Adam lr (default: the preset's model.lr_g)")
    bcap.add_argument("--seed", type=int, default=0, help="initial weights, noise and toy-scene seed")
    bcap.add_argument("--curve", type=int, default=0, help="also report the loss ratio every N steps")
    bcap.add_argument("--width-mult", type=float, default=None, help="override the preset's model.width_mult")
    bcap.add_argument("--json", action="store_true", help="(output is always JSON; accepted for symmetry)")
    bcap.set_defaults(func=_bench_capacity)

    bsep = bench.add_parser(
        "separability", help="can a fresh D tell a checkpoint's G_ema clips from real ones? (JSON)",
        description="A two-sample test with the run's own D architecture: a fresh D is trained on real clips "
        "against a fixed set of G_ema clips (no G step, no R1) and scored on held-out clips of both. accuracy "
        "near 0.5: D cannot see a difference; near 1: it can. A run whose own D loss sat at chance while a fresh "
        "D separates its samples has a problem in the game, not in D's capacity. run_d_agents: the run's own D on "
        "real windows with their agents and with them painted out (erased_lower_share near 1: D rewards agents; "
        "at or below 0.5 it does not, and G gets no reason to draw them).")
    bsep.add_argument("--ckpt", required=True, help="checkpoint (last.ckpt or iter-*.ckpt)")
    bsep.add_argument("--real", required=True, nargs="+", metavar="SHARDS", help="real shards the run trained on")
    bsep.add_argument("--num", type=int, default=64, help="clips on each side, half trained on, half held out")
    bsep.add_argument("--steps", type=int, default=150, help="Adam steps of the fresh D")
    bsep.add_argument("--batch", type=int, default=16, help="clips per side per step")
    bsep.add_argument("--lr", type=float, default=None, help="Adam lr (default: the run's model.lr_d)")
    bsep.add_argument("--seed", type=int, default=0, help="windows, noise and D initialisation seed")
    bsep.add_argument("--json", action="store_true", help="(output is always JSON; accepted for symmetry)")
    bsep.set_defaults(func=_bench_separability)

    blearn = bench.add_parser(
        "learn", help="learnability probe: train the GAN on toy traffic, read its samples (JSON)",
        description="Renders toy traffic (straight lanes, the ego, 1-3 moving cars) through the rasterizer into "
        "DIR/real, trains the probe preset with `vgtraj train` into DIR/train, writes G_ema samples to "
        "DIR/generated and compares their structure (ego, lanes, agents, diversity) with the real clips and "
        "with the untrained generator's. A rerun resumes from DIR/train/checkpoints/last.ckpt. Any other "
        "--key value goes to `vgtraj train` (e.g. --model.lr_g 0.003). Exit code 1 when learns_traffic is false.")
    blearn.add_argument("--out", default="runs/learn", help="output folder")
    blearn.add_argument("--iterations", type=int, default=None, help="training iterations (default: the preset's)")
    blearn.add_argument("--minutes", type=float, default=None, help="also stop training after this many minutes")
    blearn.add_argument("--config", default="probe", help="training preset")
    blearn.add_argument("--raster", default="cpu", help="raster preset of the toy clips")
    blearn.add_argument("--clips", type=int, default=8192, help="toy clips to train on (1,024 let D memorise them)")
    blearn.add_argument("--samples", type=int, default=64, help="clips read on each side")
    blearn.add_argument("--seed", type=int, default=0, help="toy scenes and sampling seed")
    blearn.add_argument("--json", action="store_true", help="(output is always JSON; accepted for symmetry)")
    blearn.set_defaults(func=_bench_learn, accepts_extra=True)


def _device_args(parser) -> None:
    parser.add_argument("--device", default="auto", help="auto (cuda if available), cpu, cuda, cuda:1 ...")
    parser.add_argument("--precision", default="32", choices=["32", "bf16"], help="bf16: autocast to bfloat16")


def _preset_args(parser) -> None:
    _device_args(parser)
    parser.add_argument("--width-mult", type=float, default=None, help="override the preset's model.width_mult")
    parser.add_argument("--height", type=int, default=96, help="frame rows when no data/checkpoint says")
    parser.add_argument("--width", type=int, default=54, help="frame columns when no data/checkpoint says")
    parser.add_argument("--fps", type=float, default=10.0, help="frame rate when no data/checkpoint says")
    parser.add_argument("--json", action="store_true", help="(output is always JSON; accepted for symmetry)")


# ------------------------------------------------------------------------------------------- train
TRAIN_HELP = """Presets live in conf/train/ (cpu_smoke, demo, probe, paper, paper_4gpu, paper_multinode).
trainer.max_steps counts training iterations (VideoGAN keeps global_step = G steps).
Outputs under trainer.default_root_dir: checkpoints/last.ckpt + iter-*.ckpt, samples/*.gif, wandb/ (offline
unless WANDB_MODE=online or WANDB_API_KEY is set; upload later with `wandb sync DIR/wandb/offline-run-*`),
metrics.csv (every logged scalar), config.yaml (the resolved config). Resume with --ckpt_path DIR/checkpoints/last.ckpt.
Learning curves: scene_eval.every N extracts tracks from G_ema samples every N iterations and logs the nine
JSDs and the structural read (eval/*) to W&B and metrics.csv; report.html in the run folder plots them."""


def quiet_known_warnings() -> None:
    """Lightning warnings that describe VideoGAN's design, not a problem: checkpoints are taken after the
    manual optimiser steps, and G_ema stays in eval mode."""
    import warnings

    for message in ("Using ModelCheckpoint with manual optimization", r"Found \d+ module\(s\) in eval mode"):
        warnings.filterwarnings("ignore", message=message)


def run_train(argv: list[str]) -> int:
    """LightningCLI over VideoGAN + ShardDataModule; raster size and clip length flow from the data."""
    import warnings

    from lightning.pytorch.cli import LightningCLI

    from vgtraj.metrics.callback import SceneStatsEval
    from vgtraj.training.callbacks import (
        FVDCallback,
        SamplePanel,
        checkpoint_callback,
        csv_logger,
        wandb_logger,
    )
    from vgtraj.training.datamodule import ShardDataModule
    from vgtraj.training.module import VideoGAN

    class TrainCLI(LightningCLI):
        def add_arguments_to_parser(self, parser):
            parser.link_arguments("data.raster", "model.raster", apply_on="instantiate")
            parser.link_arguments("data.clip_frames", "model.train_frames")
            # the data workers make the agent negatives (ShardDataModule), so the step does not wait for them
            parser.link_arguments("model.agent_negatives", "data.agent_negatives", compute_fn=lambda w: w > 0)
            parser.link_arguments("model.agent_negative_specks", "data.agent_specks")
            parser.add_argument("--ckpt_path", type=str | None, default=None,
                                help="resume: G, D, G_ema, optimisers, counters and data position")
            parser.add_argument("--run.checkpoint_every", type=int, default=1000, help="iterations between kept checkpoints")
            parser.add_argument("--run.wandb", type=bool, default=True, help="log to Weights & Biases (offline by default)")
            parser.add_argument("--run.project", type=str, default="vgtraj", help="W&B project")
            parser.add_argument("--run.name", type=str | None, default=None, help="W&B run name")
            parser.add_lightning_class_args(SamplePanel, "samples")
            parser.add_lightning_class_args(FVDCallback, "fvd")
            parser.add_lightning_class_args(SceneStatsEval, "scene_eval")

        def instantiate_trainer(self, **kwargs):
            run = self.config_init["run"]
            root = self.config_init["trainer"].get("default_root_dir") or "runs/train"
            self.config_init["trainer"]["default_root_dir"] = root
            self.trainer_defaults["callbacks"] = [checkpoint_callback(root, run["checkpoint_every"])]
            if self.config_init["trainer"].get("logger") in (None, True):
                resume = self.config_init.get("ckpt_path") is not None
                wandb = [wandb_logger(root, run["project"], run["name"], resume)] if run["wandb"] else []
                kwargs["logger"] = [*wandb, csv_logger(root)]
            return super().instantiate_trainer(**kwargs)

    # argv comes from `vgtraj train ...` (sys.argv stays whole so DDP can relaunch the same command)
    warnings.filterwarnings("ignore", message="LightningCLI's args parameter")
    quiet_known_warnings()
    from vgtraj.presets import config_args

    argv = config_args(argv, "train")  # --config NAME: a preset shipped with the package
    cli = TrainCLI(VideoGAN, ShardDataModule, run=False, args=argv, seed_everything_default=0,
                   save_config_kwargs={"overwrite": True}, trainer_defaults={"default_root_dir": "runs/train"},
                   parser_kwargs={"prog": "vgtraj train", "description": TRAIN_HELP})
    try:
        cli.trainer.fit(cli.model, datamodule=cli.datamodule, ckpt_path=cli.config["ckpt_path"])
    finally:
        import wandb

        if wandb.run is not None:  # Lightning leaves it open; the next run in this process would reuse it
            wandb.finish()
    return 0


def _train(args) -> int:
    return run_train(getattr(args, "extra", []))


# ---------------------------------------------------------------------------------------- generate
def _generate(args) -> int:
    from vgtraj.training.generate import generate_shards

    paths = generate_shards(args.ckpt, args.num, args.seconds, args.out, seed=args.seed, batch=args.batch,
                            per_shard=args.per_shard, device=args.device, chunk_frames=args.chunk_frames,
                            precision=args.precision, decode=args.decode)
    print(f"wrote {args.num} clips of {args.seconds:g} s to {len(paths)} shard(s) in {args.out}")
    return 0


def model_from_preset(path: str, args):
    """A VideoGAN of the preset's architecture (random weights) at the raster size given on the command line."""
    import yaml

    from vgtraj.errors import InputError
    from vgtraj.presets import preset_file
    from vgtraj.training.module import VideoGAN

    try:
        with open(preset_file("train", path)) as f:
            cfg = yaml.safe_load(f) or {}
    except (OSError, yaml.YAMLError) as exc:
        raise InputError(path, f"cannot read preset: {exc}") from None
    model = dict(cfg.get("model") or {})
    model["train_frames"] = int((cfg.get("data") or {}).get("clip_frames", model.get("train_frames", 128)))
    if getattr(args, "clip_frames", None):  # keep the preset's generated-vs-trained margin
        margin = int(model.get("gen_frames", 160)) - model["train_frames"]
        model["train_frames"], model["gen_frames"] = args.clip_frames, args.clip_frames + max(0, margin)
    from vgtraj.raster.config import DEFAULT_PALETTE

    # the default palette too, so options that read it (model.agent_negatives) run here as in training
    model["raster"] = {"height": args.height, "width": args.width, "fps": args.fps,
                       "palette": {k: list(v) for k, v in DEFAULT_PALETTE.items()}}
    if args.width_mult is not None:
        model["width_mult"] = args.width_mult
    try:
        return VideoGAN(**model), cfg
    except TypeError as exc:
        raise InputError(path, f"model section does not fit VideoGAN: {exc}") from None


def _bench_generate(args) -> int:
    from vgtraj.training.generate import bench_generate, generator_from_checkpoint, pick_device

    device = pick_device(args.device)
    if args.ckpt:
        G, hparams, _ = generator_from_checkpoint(args.ckpt, device)
        fps = float((hparams.get("raster") or {}).get("fps", args.fps))
    else:
        model, _ = model_from_preset(args.config, args)
        G, fps = model.G_ema.to(device), args.fps
    result = bench_generate(G, fps, args.seconds, args.runs, args.batch, device, args.precision, args.chunk_frames)
    result["source"] = args.ckpt or args.config
    print(json.dumps(result, sort_keys=True))
    return 0


def _bench_train(args) -> int:
    import lightning as L
    import torch
    from torch.utils.data import DataLoader, IterableDataset

    from vgtraj.errors import VgtrajError
    from vgtraj.training.generate import pick_device

    model, cfg = model_from_preset(args.config, args)
    batch = args.batch or int((cfg.get("data") or {}).get("batch_size", 2))
    shape = (3, model.hparams.train_frames, args.height, args.width)

    # with agent negatives, D also scores erased copies of the windows that show agents: two in three
    # of the demo's, and twice that many with specks (what the data workers would hand the step)
    negatives = (batch * 2 // 3) * (2 if model.hparams.agent_negative_specks else 1) \
        if model.hparams.agent_negatives > 0 else 0

    class RandomClips(IterableDataset):  # throughput only: content does not change the cost
        def __iter__(self):
            g = torch.Generator().manual_seed(0)
            while True:
                out = {"video": torch.rand((batch, *shape), generator=g) * 2 - 1}
                if negatives:
                    out["negatives"] = torch.rand((negatives, *shape), generator=g) * 2 - 1
                yield out

    class Timer(L.Callback):
        def __init__(self):
            self.stamps = []

        def on_train_batch_end(self, trainer, *_):
            if torch.cuda.is_available():
                torch.cuda.synchronize()
            self.stamps.append(time.perf_counter())

    device = pick_device(args.device)
    quiet_known_warnings()
    timer = Timer()
    precision = "bf16-mixed" if args.precision == "bf16" else "32-true"
    trainer = L.Trainer(accelerator="gpu" if device.type == "cuda" else "cpu", devices=1, precision=precision,
                        max_steps=args.warmup + args.steps, logger=False, enable_checkpointing=False,
                        enable_progress_bar=False, enable_model_summary=False, callbacks=[timer],
                        default_root_dir=os.environ.get("TMPDIR", "/tmp"))
    trainer.fit(model, train_dataloaders=DataLoader(RandomClips(), batch_size=None))
    stamps = timer.stamps[max(0, args.warmup - 1):]  # each timed iteration ends one interval
    per_step = [b - a for a, b in zip(stamps, stamps[1:])]
    if not per_step:
        raise VgtrajError("bench train needs --warmup >= 1 or --steps >= 2")
    median = statistics.median(per_step)
    timed = len(per_step)
    result = {"clips_per_s": round(batch / median, 4), "s_per_iteration": round(median, 4),
              "batch": batch, "frames": shape[1], "height": args.height, "width": args.width,
              "device": str(device), "precision": precision, "iterations_timed": timed,
              "params_G": sum(p.numel() for p in model.G.parameters()),
              "params_D": sum(p.numel() for p in model.D.parameters()), "negatives_per_batch": negatives,
              "source": args.config}
    print(json.dumps(result, sort_keys=True))
    return 0


def _capacity_clips(args, frames: int):
    """uint8 [N,T,H,W,3]: the first clips of --shards, or toy traffic through the rasterizer."""
    import numpy as np

    from vgtraj.errors import VgtrajError

    if args.shards:
        from vgtraj.training.probe import first_clips

        clips = first_clips(args.shards, args.clips, frames)
        if len(clips) < args.clips:
            raise VgtrajError(f"{args.shards} holds fewer than {args.clips} clips of >= {frames} frames")
        return np.stack([c.frames[:frames] for c in clips]), clips[0].meta.get("fps", 10.0)
    from vgtraj.raster.config import load_raster_config
    from vgtraj.sources.toy import toy_clips

    cfg = load_raster_config(args.raster)
    return np.stack([c.frames for c in toy_clips(args.clips, cfg, frames, seed=args.seed)]), cfg.fps


def _bench_capacity(args) -> int:
    import yaml

    from vgtraj.presets import preset_file
    from vgtraj.training.capacity import fit_clips

    path = str(preset_file("train", args.config))
    with open(path) as f:
        cfg = yaml.safe_load(f) or {}
    frames = args.frames or int((cfg.get("data") or {}).get("clip_frames", 16))
    clips, fps = _capacity_clips(args, frames)
    args.height, args.width, args.fps, args.clip_frames = clips.shape[2], clips.shape[3], fps, frames
    import torch

    torch.manual_seed(args.seed)  # G's initial weights: the same command fits the same G
    model, _ = model_from_preset(path, args)
    h = model.hparams
    result = fit_clips(model.G, clips, steps=args.steps, lr=args.lr or h.lr_g, seed=args.seed,
                       log_every=args.curve)
    result.update(source=args.config, data=args.shards or f"toy:{args.raster}",
                  params_G=sum(p.numel() for p in model.G.parameters()),
                  verdict=("worth GAN time" if result["passes"] else
                           f"NOT worth GAN time: ratio {result['ratio']} > {result['pass_ratio']} after "
                           f"{args.steps} steps (widen G or lower the raster scale)"))
    print(json.dumps(result, sort_keys=True))
    return 0


def _bench_learn(args) -> int:
    from vgtraj.training.probe import run_probe

    result = run_probe(args.out, iterations=args.iterations, minutes=args.minutes, preset=args.config,
                       raster=args.raster, clips=args.clips, samples=args.samples, seed=args.seed,
                       extra=getattr(args, "extra", []))
    print(json.dumps(result, sort_keys=True))
    return 0 if result["learns_traffic"] else 1


def _bench_separability(args) -> int:
    import itertools

    import torch

    from vgtraj.errors import VgtrajError
    from vgtraj.shards import iter_clips
    from vgtraj.training.generate import clip_seed, generator_from_checkpoint, load_checkpoint, synthesize
    from vgtraj.training.separability import (
        agent_sensitivity,
        discriminator_factory,
        fresh_d_accuracy,
        real_windows,
    )

    if args.num < 4 or args.steps < 1:
        raise VgtrajError("--num must be at least 4 and --steps at least 1")
    ckpt = load_checkpoint(args.ckpt)
    make_d, frames, run_d_state = discriminator_factory(ckpt, args.ckpt)
    G, hparams, info = generator_from_checkpoint(args.ckpt, torch.device("cpu"), ckpt)  # one read
    try:
        clips = list(itertools.islice(iter_clips(args.real), args.num))  # bounded memory
        real = real_windows([c.frames for c in clips], frames, args.num, args.seed)
    except ValueError as exc:
        raise VgtrajError(f"{' '.join(args.real)}: {exc}") from None
    fake = synthesize(G, [clip_seed(args.seed, i) for i in range(args.num)], frames, torch.device("cpu"))
    if fake.shape[1:] != real.shape[1:]:
        raise VgtrajError(f"generated clips {fake.shape[1:]} and real windows {real.shape[1:]} differ in shape: "
                          "are these the shards the run trained on?")
    run_d = make_d()
    run_d.load_state_dict(run_d_state)
    palette = clips[0].meta.get("palette")
    palette = palette if isinstance(palette, dict) else None
    try:  # before the fresh D trains: the same windows, the run's own D
        own = agent_sensitivity(run_d, real, palette, fake, args.batch) if palette else None
    except ValueError as exc:
        own = {"skipped": str(exc)}
    beta1 = float(hparams.get("beta1", 0.0))
    result = fresh_d_accuracy(make_d, real, fake, steps=args.steps, batch=args.batch,
                              lr=args.lr or float(hparams.get("lr_d", 0.002)),
                              betas=(beta1, float(hparams.get("beta2", 0.99))), seed=args.seed)
    result.update(source=args.ckpt, iteration=info["iteration"], frames=frames,
                  run_d_agents=own or {"skipped": "the real clips' meta has no palette"})
    print(json.dumps(result, sort_keys=True))
    return 0

