"""The LongVideoGAN training recipe as a LightningModule (manual optimisation, G and D alternate).

One training iteration = one real batch and one batch of G's clips = a D step, every ``r1_interval``
iterations a lazy R1 step on the same real batch, then a G step and a G_ema update.
D is stepped through its raw optimiser so Lightning's ``global_step`` counts G steps only: it equals
the iteration count, and ``trainer.max_steps``, checkpoint intervals and logging steps all mean
iterations. (That bypasses Lightning's precision hook for D, hence ``16-mixed`` is refused:
bf16-mixed needs no grad scaler.)

All randomness of a step (noise, window crop, augmentation) comes from a generator seeded by
(seed, rank, iteration), so a resumed run repeats the uninterrupted one exactly and ranks differ.
"""

from __future__ import annotations

import contextlib
import copy

import lightning as L
import torch
import torch.nn.functional as F
import yaml

from vgtraj.errors import VgtrajError
from vgtraj.training.ema import ema_beta, update_ema
from vgtraj.training.lookahead import SlowWeights

DEFAULT_RASTER = {"height": 96, "width": 54, "fps": 10.0}


def build_generator(hparams) -> torch.nn.Module:
    """The generator a checkpoint's hyper-parameters describe (shared by training and generation).

    Under `vgtraj train` the hyper-parameters are the command line's config, so a value given as
    ``--model.generator.output_clamp false`` is still the string 'false' here (truthy): read as YAML."""
    from vgtraj.models import Generator

    raster = {**DEFAULT_RASTER, **(hparams.get("raster") or {})}
    kwargs = dict(_parsed_values(hparams.get("generator")) or {})
    background = (raster.get("palette") or {}).get("background", (255, 255, 255))
    kwargs.setdefault("rgb_offset", tuple(float(c) / 127.5 - 1.0 for c in background))
    if kwargs.get("head") == "layered":
        from vgtraj.models.layered import palette_colours

        kwargs.setdefault("head_colours", palette_colours(raster.get("palette")))
    return Generator(height=int(raster["height"]), width=int(raster["width"]), width_mult=hparams["width_mult"],
                     noise_channels=hparams["noise_channels"], **kwargs)


def build_discriminator(hparams) -> torch.nn.Module:
    """The discriminator a checkpoint's hyper-parameters describe (shared by training and
    ``bench separability``)."""
    from vgtraj.models import Discriminator

    raster = {**DEFAULT_RASTER, **(hparams.get("raster") or {})}
    return Discriminator(height=int(raster["height"]), width=int(raster["width"]),
                         num_frames=int(hparams.get("train_frames", 128)), width_mult=float(hparams.get("width_mult", 1.0)),
                         **(_parsed_values(hparams.get("discriminator")) or {}))


def _parsed_values(options: dict | None) -> dict | None:
    """Command-line values of the dict-typed options arrive as strings (``--model.augment.translation
    0.125`` gives '0.125'); read each as YAML, so numbers, booleans and lists get their types. A string
    that is not YAML stays a string, for the option's own check to refuse."""
    if options is None:
        return None
    return {k: _yaml_or_string(v) if isinstance(v, str) else v for k, v in options.items()}


def _yaml_or_string(value: str):
    try:
        return yaml.safe_load(value)
    except yaml.YAMLError:
        return value


def halves_l1(x: torch.Tensor) -> torch.Tensor:
    """Mean |x_i - x_(i + B/2)| over the pairs the batch's two halves make: how much its items differ."""
    half = x.shape[0] // 2
    return (x[:half] - x[half:2 * half]).abs().mean()


def mode_seeking_penalty(video: torch.Tensor, z: torch.Tensor, pool: int = 1) -> torch.Tensor:
    """MSGAN's term (Mao et al. 2019): the inverse of how much G's clips differ per unit of noise
    difference, over pairs made of the batch's two halves. Clips that ignore their noise make it large.

    ``pool`` > 1 compares ``pool``×``pool`` block means of the frames: per pixel, the L1 term pushes every
    pixel of a pair apart equally hard however little they differ, which speckle satisfies as well as a
    different layout does; a block mean moves only when a region does."""
    if pool > 1:
        video = F.avg_pool3d(video, (1, pool, pool), ceil_mode=True)
    return 1.0 / (halves_l1(video) / halves_l1(z) + 1e-5)


def _grey_weight(x: torch.Tensor) -> torch.Tensor:
    """[B,1,T,H,W]: 1 where a pixel is grey (chroma below 0.15 in [-1, 1] pixels: road, lanes, ego), 0 where
    it is coloured (above 0.25; every agent colour of the renderer is at least 0.225), linear between."""
    x = x.detach()
    chroma = (x.amax(dim=1, keepdim=True) - x.amin(dim=1, keepdim=True)) / 2
    return (1 - (chroma - 0.15) / 0.1).clamp(0, 1)


COVERAGE_MATCHES = ("nearest", "assignment")


def coverage_pairs(fake: torch.Tensor, real: torch.Tensor, match: str = "nearest") -> tuple[torch.Tensor, torch.Tensor]:
    """(fake indices, real indices) of the clips each real clip pulls, in real-clip order, by least L1
    (``coverage_penalty`` says what ``match`` does)."""
    if match not in COVERAGE_MATCHES:
        raise VgtrajError(f"coverage match must be one of {COVERAGE_MATCHES}, got {match!r}")
    with torch.no_grad():  # the choice needs no gradient, and all pairs at once would hold B² clips in the graph
        dist = torch.cdist(fake.flatten(1).float(), real.flatten(1).float(), p=1)
        if match == "assignment":
            from scipy.optimize import linear_sum_assignment

            fakes, reals = (torch.as_tensor(i, device=fake.device) for i in linear_sum_assignment(dist.cpu().numpy()))
            order = reals.argsort()  # pairs in real-clip order, as the nearest rule lists them
            return fakes[order], reals[order]
        return dist.argmin(dim=0), torch.arange(real.shape[0], device=fake.device)


def coverage_penalty(fake: torch.Tensor, real: torch.Tensor, grey_only: bool = False,
                     match: str = "nearest", pairs: tuple[torch.Tensor, torch.Tensor] | None = None) -> torch.Tensor:
    """IMLE-style coverage (Li & Malik 2018; beside a GAN, Yu et al. 2020's Inclusive GAN): real clips pull
    fake clips (mean L1) towards themselves. A GAN alone lets all samples sit in the mode D lets pass; here
    every layout in the batch has a sample heading for it.

    ``match`` says which fake each real clip pulls: ``nearest``, the fake nearest to it (IMLE's rule; a
    fake near no real is left to D, and several reals may share one fake); ``assignment``, a one-to-one
    matching of least total distance (``scipy.optimize.linear_sum_assignment``), so every fake is pulled
    by a real of its own and none is left to drift (on the demo the fakes no real picked were the junk
    samples, docs/learning.md). ``grey_only`` pulls only on pixels grey in both clips, leaving coloured
    ones (agents, lights) to D; the match is still made on all pixels. Pulls on each clip's mean over
    time and on hue-free pixels were tried and dropped: the first buys motion with blobs that flicker
    on and off, the second did not make the agents any crisper (docs/learning.md, session 24). ``pairs``:
    ``coverage_pairs``' answer, where the caller already has it."""
    real = real.detach()
    fakes, reals = pairs if pairs is not None else coverage_pairs(fake, real, match)
    picked, target = fake[fakes], real[reals]
    pull = (picked - target).abs()
    return (_grey_weight(picked) * _grey_weight(target) * pull).mean() if grey_only else pull.mean()


def category_pull_penalty(log_categories: torch.Tensor, real: torch.Tensor, head,
                          pairs: tuple[torch.Tensor, torch.Tensor]) -> torch.Tensor:
    """Cross-entropy of the layered head's per-pixel categories [B, 7, T, H, W] against those of the real
    clip each fake is paired with (``coverage_pairs``; ``head.categories`` reads the real pixels).

    Why beside the L1 pull: where the head's softmax has settled on a wrong layer, the L1 of the frame
    has almost no gradient on the logits (it goes through p·(1 - p)), while the cross-entropy's is p - y
    at any p. A small weight leaves the rest to L1 and D (against coverage 100 it holds an agent haze
    below about 0.003 × weight of a pixel where L1's median says none) and pulls a stuck pixel out:
    on the demo's seed 0 the ego's box settled in agent and signal colours (docs/learning.md,
    session 28)."""
    fakes, reals = pairs
    with torch.no_grad():
        target = head.categories(real[reals].detach().float())
    return F.nll_loss(log_categories[fakes].float(), target)


def sample_variation_rank(x: torch.Tensor) -> float:
    """Participation ratio of the channel covariance of ``x`` [B, C, ...] once each position's batch mean is
    taken out: how many directions of its channels carry what differs between samples (1 to C)."""
    from vgtraj.metrics.structure import participation_ratio

    f = (x.float() - x.float().mean(dim=0, keepdim=True)).transpose(0, 1).flatten(1)
    return participation_ratio(torch.linalg.eigvalsh(f @ f.T / f.shape[1]).cpu().numpy())


def step_seed(seed: int, rank: int, iteration: int) -> int:
    return ((seed * 1_000_003 + rank) * 1_000_003 + iteration) % (2**63 - 1)


class VideoGAN(L.LightningModule):
    """Video GAN training.

    Args:
        raster: raster parameters of the data (height, width, fps, ppm, palette); linked from the data
            module, stored in the checkpoint so generation needs only the checkpoint.
        train_frames: frames D sees (linked from ``data.clip_frames``).
        gen_frames: frames G synthesises per training clip; a random ``train_frames`` window is cropped.
        width_mult: channel multiplier of G and D (1.0 = the paper's network).
        noise_channels: i.i.d. noise channels fed to G's temporal filters.
        generator, discriminator: extra keyword arguments for ``vgtraj.models.Generator`` / ``Discriminator``.
        augment: fields of ``vgtraj.models.AugmentConfig`` (applied to every D input).
        lr_g, lr_d: Adam learning rates; D's lr and betas are corrected for the lazy R1 schedule.
        beta1, beta2: Adam betas.
        r1_gamma, r1_interval: R1 weight and laziness (0 disables R1).
        ema_half_life_kimg, ema_rampup_kimg: G_ema half-life in thousands of clips, linear ramp-up.
        blur_sigma, blur_fade_kimg: Gaussian blur (pixels) of every D input at the start, fading
            linearly to none over ``blur_fade_kimg`` (StyleGAN3's D-input blur; 0 = off): D compares
            coarse layout first, which speeds up short runs.
        lr_decay: both learning rates fall linearly to 0 at ``trainer.max_steps`` (a fixed-budget run
            ends on settled weights instead of wherever the last steps threw them).
        mode_seeking: weight of ``mode_seeking_penalty`` in G's loss (0 = off). The ``batchnorm``
            synthesis collapses onto one sample without it (docs/learning.md).
        mode_seeking_pool: block size (pixels) over which the mode-seeking term compares clips (1 = pixels).
        d_steps: D steps per iteration (WGAN's n_critic); the extra ones, before the usual one, each
            on a fresh batch of G's clips (no gradient to G) and the iteration's real batch.
        lookahead_k, lookahead_alpha: lookahead-minmax (``vgtraj.training.lookahead``): every
            ``lookahead_k`` iterations G's and D's weights are pulled back to slow copies moved
            ``lookahead_alpha`` of the way to them (0 = off).
        agent_negatives: weight of a third term in D's loss, the real windows of the batch with their
            agents painted out (``erase_window``) scored as fakes (negative data augmentation, Sinha et al.
            2021; 0 = off). Left alone, D barely looks at agents: a third of real windows show none, so an
            empty road looks real and G is never asked for agent boxes (docs/learning.md). This makes an
            agent-free window look less real than it is, a bias toward traffic set by the weight. `vgtraj
            train` has the data workers make them (``batch["negatives"]``, ``ShardDataModule``); a batch
            without them gets them made here, on the host.
        agent_negative_specks: with ``agent_negatives``, also the same windows with every agent shrunk to
            a speck of this many pixels square (0 = off; ``erase_window``), half of the negatives then: what
            G draws for agents on CPU budgets, and never a real agent, so no bias.
        coverage: weight of ``coverage_penalty`` in G's loss (0 = off): real clips of the batch pull
            fakes by L1 (which ones: ``coverage_match``), so the samples spread over the layouts instead of
            sharing one.
        coverage_grey: the coverage pull counts only grey pixels (road, lanes, ego), so it never paints
            out the agents D asks for (docs/learning.md has both measured on the demo).
        coverage_match: which fake each real clip pulls (``coverage_penalty``): ``nearest`` (IMLE's
            rule) or ``assignment`` (one-to-one, every fake pulled by one real).
        coverage_end: the coverage weight at ``trainer.max_steps``, reached linearly from ``coverage`` (None:
            the weight stays ``coverage``): the pull lays out the scenes early and leaves more of the end of
            the run to D.
        category_pull: weight of ``category_pull_penalty`` in G's loss (0 = off; needs ``generator.head``
            layered): each fake's pixel categories pulled by cross-entropy towards those of the real clip
            the coverage match pairs it with, so no pixel stays stuck in a saturated wrong layer.
        seed: randomness of noise, crops and augmentation.
    """

    def __init__(self, raster: dict | None = None, train_frames: int = 128, gen_frames: int = 160,
                 width_mult: float = 1.0, noise_channels: int = 8, generator: dict | None = None,
                 discriminator: dict | None = None, augment: dict | None = None, lr_g: float = 0.003,
                 lr_d: float = 0.002, beta1: float = 0.0, beta2: float = 0.99, r1_gamma: float = 1.0,
                 r1_interval: int = 16, ema_half_life_kimg: float = 37.0, ema_rampup_kimg: float | None = 200.0,
                 blur_sigma: float = 0.0, blur_fade_kimg: float = 0.0, lr_decay: bool = False, seed: int = 0,
                 mode_seeking: float = 0.0, mode_seeking_pool: int = 1, d_steps: int = 1,
                 lookahead_k: int = 0, lookahead_alpha: float = 0.5, agent_negatives: float = 0.0,
                 agent_negative_specks: int = 0, coverage: float = 0.0, coverage_grey: bool = False,
                 coverage_match: str = "nearest", coverage_end: float | None = None, category_pull: float = 0.0):
        super().__init__()
        from vgtraj.models import AugmentConfig

        generator, discriminator, augment = (_parsed_values(d) for d in (generator, discriminator, augment))
        if d_steps < 1:
            raise VgtrajError(f"model.d_steps must be at least 1, got {d_steps}")
        if lookahead_k < 0 or not 0.0 < lookahead_alpha <= 1.0:
            raise VgtrajError(f"model.lookahead_k must be >= 0 and lookahead_alpha in (0, 1], got "
                              f"{lookahead_k} and {lookahead_alpha}")
        if agent_negatives < 0 or agent_negative_specks < 0:
            raise VgtrajError(f"model.agent_negatives and agent_negative_specks must be >= 0, got {agent_negatives} "
                              f"and {agent_negative_specks}")
        if coverage < 0 or (coverage_end is not None and coverage_end < 0):
            raise VgtrajError(f"model.coverage and coverage_end must be >= 0, got {coverage} and {coverage_end}")
        if coverage_match not in COVERAGE_MATCHES:
            raise VgtrajError(f"model.coverage_match must be one of {COVERAGE_MATCHES}, got {coverage_match!r}")
        if category_pull < 0:
            raise VgtrajError(f"model.category_pull must be >= 0, got {category_pull}")
        if category_pull > 0 and (generator or {}).get("head") != "layered":
            raise VgtrajError("model.category_pull reads the layered head's categories: set "
                              "model.generator.head layered, or model.category_pull 0")
        if gen_frames < train_frames:
            raise VgtrajError(f"model.gen_frames ({gen_frames}) must be >= train_frames ({train_frames})")
        self.save_hyperparameters()
        self.automatic_optimization = False
        self.raster = {**DEFAULT_RASTER, **(raster or {})}
        self.G = build_generator(self.hparams)
        self.D = build_discriminator(self.hparams)
        self.G_ema = copy.deepcopy(self.G).eval().requires_grad_(False)
        self.lookahead = SlowWeights(self.G, self.D) if lookahead_k > 0 else None
        self.augment_cfg = AugmentConfig(**(augment or {}))
        self.register_buffer("nimg", torch.zeros((), dtype=torch.int64))  # clips seen, all ranks
        self.skipped_clips = 0  # short/unreadable clips skipped by this rank's data stream
        self.last_real: torch.Tensor | None = None  # for the sample panel
        self._drift_z: torch.Tensor | None = None  # fixed noise whose clips _dynamics follows
        self._drift_prev: torch.Tensor | None = None
        self._readout: torch.Tensor | None = None  # fixed random read-out of those clips, for _block_say

    # ---------------------------------------------------------------- helpers
    def configure_optimizers(self):
        h = self.hparams
        c = h.r1_interval / (h.r1_interval + 1) if h.r1_gamma > 0 and h.r1_interval > 0 else 1.0
        opt_g = torch.optim.Adam(self.G.parameters(), lr=h.lr_g, betas=(h.beta1, h.beta2))
        opt_d = torch.optim.Adam(self.D.parameters(), lr=h.lr_d * c, betas=(h.beta1**c, h.beta2**c))
        return [opt_g, opt_d]

    def setup(self, stage: str) -> None:
        precision = str(self.trainer.precision) if self._trainer is not None else "32"
        if "16" in precision and "bf16" not in precision:
            raise VgtrajError(f"precision {precision} needs a grad scaler for R1; use bf16-mixed or 32-true")
        if self.hparams.agent_negatives > 0:
            from vgtraj.training.separability import require_palette

            require_palette(self.raster, "the model's raster (data.raster)")
        schedules = {"lr_decay": (self.hparams.lr_decay, "the rates reach 0"),
                     "coverage_end": (self.hparams.coverage_end is not None, "the coverage weight reaches it")}
        for flag, (used, what) in schedules.items():
            if used and self._trainer is not None and not (self.trainer.max_steps or 0) > 0:
                raise VgtrajError(f"model.{flag} needs trainer.max_steps (the iteration at which {what})")

    def run_fraction(self, iteration: int) -> float:
        """How far ``iteration`` is through the run, 0 to 1 (``trainer.max_steps`` > 0: checked in setup):
        the clock of the linear schedules (``lr_decay``, ``coverage_end``)."""
        return min(1.0, iteration / self.trainer.max_steps)

    def coverage_weight(self, iteration: int) -> float:
        """``coverage`` at iteration 0, moving linearly to ``coverage_end`` at ``trainer.max_steps``."""
        h = self.hparams
        if h.coverage_end is None:
            return float(h.coverage)
        return float(h.coverage + (h.coverage_end - h.coverage) * self.run_fraction(iteration))

    def blur_now(self) -> float:
        """D-input blur σ at the current clip count (linear fade, see ``blur_sigma``)."""
        h = self.hparams
        if h.blur_sigma <= 0 or h.blur_fade_kimg <= 0:
            return 0.0
        return h.blur_sigma * max(0.0, 1.0 - float(self.nimg) / (1000.0 * h.blur_fade_kimg))

    def _augment(self, video: torch.Tensor, gen: torch.Generator) -> torch.Tensor:
        from vgtraj.models.augment import augment_video, blur_video

        return augment_video(blur_video(video, self.blur_now()), self.augment_cfg, generator=gen)

    def _fake(self, batch: int, gen: torch.Generator, categories: bool = False):
        """(G's clips [B,3,train_frames,H,W], their noise, the whole ``gen_frames`` clips they are random
        windows of, and with ``categories`` the windows' category log-probabilities [B,7,train_frames,H,W],
        else None)."""
        h = self.hparams
        z = self.G.make_noise(batch, h.gen_frames, generator=gen, device=self.device)
        video, log_categories = self.G(z, categories=True) if categories else (self.G(z), None)
        if h.gen_frames == h.train_frames:
            return video, z, video, log_categories
        starts = torch.randint(0, h.gen_frames - h.train_frames + 1, (batch,), generator=gen, device=gen.device)

        def windows(x: torch.Tensor) -> torch.Tensor:
            return torch.stack([v[:, s:s + h.train_frames] for v, s in zip(x, starts.tolist())])

        return windows(video), z, video, None if log_categories is None else windows(log_categories)

    @contextlib.contextmanager
    def _buffers_put_back(self):
        """G's buffers (BatchNorm statistics, magnitude EMAs) as they were on entry, after the block: a
        measuring forward in training mode changes nothing in the run."""
        saved = [b.detach().clone() for b in self.G.buffers()]
        try:
            yield
        finally:
            with torch.no_grad():
                for buffer, value in zip(self.G.buffers(), saved):
                    buffer.copy_(value)

    def _clips_without_side_effects(self, z: torch.Tensor) -> torch.Tensor:
        """G(z) in G's current mode, G's buffers put back."""
        with self._buffers_put_back(), torch.no_grad():
            return self.G(z).float()

    def _dynamics(self, z: torch.Tensor, before: torch.Tensor, real: torch.Tensor) -> dict:
        """How G moves (pixels in [-1,1], mean absolute differences), logged at logging steps:
        ``g_step_l1``, this iteration's G step; ``g_drift_l1``, the move of a fixed batch of clips since the
        previous logging step, ``log_every_n_steps`` steps back (a directed G drifts about that many
        steps' worth, a random walk only its square root); ``real_spread_l1``, how much two real clips of
        the batch differ, the scale to read both by (docs/learning.md)."""
        out = {"dynamics/g_step_l1": (self._clips_without_side_effects(z) - before.detach().float()).abs().mean()}
        if self._drift_z is None:  # the same clips in every run of this seed, resumed or not
            fixed = torch.Generator(device=self.device).manual_seed(step_seed(self.hparams.seed, self.global_rank, -1))
            self._drift_z = self.G.make_noise(z.shape[0], self.hparams.gen_frames, generator=fixed, device=self.device)
        now, say = self._drift_clips_and_block_say()
        if self._drift_prev is not None:
            out["dynamics/g_drift_l1"] = (now - self._drift_prev).abs().mean()
        self._drift_prev = now
        if real.shape[0] >= 2:
            out["dynamics/real_spread_l1"] = halves_l1(real)
        out.update(say)
        return out

    def _drift_clips_and_block_say(self) -> tuple[torch.Tensor, dict]:
        """G's clips of the fixed drift noise, and from the same forward ``dynamics/say/t<k>`` and ``f<k>``:
        how much each temporal and per-frame block of G still has a say in them, as the gradient of a fixed
        random linear read-out of the clips with respect to the block's two convs, relative to their weight
        norm. In the demo the blocks on the coarsest grids, where w first becomes a layout, lose 13-20x of
        it within 25 iterations while the frame blocks keep theirs (docs/learning.md).
        ``torch.autograd.grad`` leaves ``.grad`` alone and G's buffers are put back, so measuring changes
        nothing in the run. ``dynamics/rank/<block>``: along how many directions of its channels the block's
        output varies from clip to clip (``sample_variation_rank``); in the demo the temporal blocks after the
        first fall from 23-41 directions at initialisation to 3-9 at iteration 25 and 1.3-4 at 750, every
        sample drawn from the same few features (docs/learning.md)."""
        blocks = [(f"t{k}", b) for k, b in enumerate(self.G.temporal_blocks)]
        blocks += [(f"f{k}", b) for k, b in enumerate(self.G.frame_blocks)]
        weights = [w for _, b in blocks for w in (b.conv0.weight, b.conv1.weight)]
        outputs = {}

        def keep(name):
            def hook(module, inputs, output):  # returns None: the block's output goes on unchanged
                outputs[name] = output.detach()
            return hook

        hooks = [b.register_forward_hook(keep(name)) for name, b in blocks]
        with self._buffers_put_back(), torch.enable_grad():
            try:
                video = self.G(self._drift_z).float()
            finally:
                for hook in hooks:
                    hook.remove()
            if self._readout is None or self._readout.shape != video.shape:
                fixed = torch.Generator(device=self.device).manual_seed(
                    step_seed(self.hparams.seed, self.global_rank, -2))
                self._readout = torch.randn(video.shape, generator=fixed, device=self.device)
            grads = torch.autograd.grad((video * self._readout).mean(), weights)
        say = {}
        with torch.no_grad():
            for k, (name, _) in enumerate(blocks):
                g, w = grads[2 * k: 2 * k + 2], weights[2 * k: 2 * k + 2]
                say[f"dynamics/say/{name}"] = torch.sqrt(sum(x.square().sum() for x in g) / sum(x.square().sum() for x in w))
                say[f"dynamics/rank/{name}"] = sample_variation_rank(outputs[name])
        return video.detach(), say

    def on_save_checkpoint(self, checkpoint: dict) -> None:
        checkpoint["vgtraj"] = {"skipped_clips": self.skipped_clips}

    def on_load_checkpoint(self, checkpoint: dict) -> None:
        self.skipped_clips = int(checkpoint.get("vgtraj", {}).get("skipped_clips", 0))

    def _decay_lr(self, opt_g, opt_d, iteration: int) -> None:
        factor = 1.0 - self.run_fraction(iteration)
        for opt in (opt_g, opt_d):  # the rate each group was built with, scaled (R1 correction kept)
            for group in opt.optimizer.param_groups:
                group["lr"] = group.setdefault("initial_lr", group["lr"]) * factor

    def _step_d(self, opt) -> None:
        opt.optimizer.step()  # raw step: keeps global_step == iterations (see module docstring)

    # ---------------------------------------------------------------- training
    def training_step(self, batch: dict, batch_idx: int):
        h = self.hparams
        real = batch["video"]
        b = real.shape[0]
        iteration = self.trainer.global_step
        gen = torch.Generator(device=self.device)
        gen.manual_seed(step_seed(h.seed, self.global_rank, iteration))
        opt_g, opt_d = self.optimizers()
        if h.lr_decay:
            self._decay_lr(opt_g, opt_d, iteration)

        negatives = self._agent_negatives(batch) if h.agent_negatives > 0 else None
        # One G forward per iteration serves both steps (G's forward is ~15 % of an iteration on CPU):
        # D steps on the detached clips, then G steps through the same graph against the updated D.
        with self.toggled_optimizer(opt_d):
            for _ in range(h.d_steps - 1):
                with torch.no_grad():
                    extra = self._fake(b, gen)[0]
                self._d_step(extra, real, gen, opt_d, negatives)
        fake, z, whole, log_categories = self._fake(b, gen, categories=h.category_pull > 0)
        with self.toggled_optimizer(opt_d):
            loss_d, logits_real, logits_fake, logits_negative = self._d_step(fake.detach(), real, gen, opt_d,
                                                                             negatives)
            r1 = self._r1_step(real, gen, opt_d) if h.r1_gamma > 0 and iteration % h.r1_interval == 0 else None

        with self.toggled_optimizer(opt_g):
            logits_gen = self.D(self._augment(fake, gen)).float()
            loss_g = F.softplus(-logits_gen).mean()
            if h.mode_seeking > 0 and b >= 2:
                loss_g = loss_g + h.mode_seeking * mode_seeking_penalty(fake, z, h.mode_seeking_pool)
            coverage_weight = self.coverage_weight(iteration)
            pulls = max(h.coverage, h.coverage_end or 0.0) > 0
            pairs = coverage_pairs(fake, real, h.coverage_match) if pulls or h.category_pull > 0 else None
            coverage = coverage_penalty(fake, real, h.coverage_grey, pairs=pairs) if pulls else None
            if coverage is not None:
                loss_g = loss_g + coverage_weight * coverage
            categories = (category_pull_penalty(log_categories, real, self.G.layered, pairs)
                          if h.category_pull > 0 else None)
            if categories is not None:
                loss_g = loss_g + h.category_pull * categories
            opt_g.zero_grad(set_to_none=True)
            self.manual_backward(loss_g)
            opt_g.step()
        if self.lookahead is not None and (iteration + 1) % h.lookahead_k == 0:
            self.lookahead.sync(h.lookahead_alpha, self.G, self.D)
        logging_step = (iteration + 1) % max(1, self.trainer.log_every_n_steps) == 0
        dynamics = self._dynamics(z, whole, real) if logging_step else {}
        clips = b * self.trainer.world_size
        self.nimg += clips
        update_ema(self.G_ema, self.G, ema_beta(clips, int(self.nimg), h.ema_half_life_kimg, h.ema_rampup_kimg))

        self.skipped_clips += int(batch["skipped"].sum()) if "skipped" in batch else 0
        self.last_real = real.detach()
        metrics = {"loss/G": loss_g.detach(), "loss/D": loss_d,
                   "scores/real": logits_real.mean(), "scores/fake": logits_fake.mean(),
                   "progress/kimg": self.nimg.float() / 1000.0, "progress/iteration": float(iteration + 1),
                   "progress/blur_sigma": self.blur_now()}
        metrics.update(dynamics)
        if logits_negative is not None:  # D's score of the real batch with its agents painted out
            metrics["scores/agents_erased"] = logits_negative.mean()
        if r1 is not None:
            metrics["loss/R1"] = r1
        if coverage is not None:
            metrics["loss/coverage"] = coverage.detach()
            metrics["loss/coverage_weight"] = coverage_weight
        if categories is not None:
            metrics["loss/categories"] = categories.detach()
        self.log_dict(metrics, prog_bar=False, on_step=True, on_epoch=False)
        self.log("data/skipped_clips", float(self.skipped_clips), on_step=True, on_epoch=False,
                 reduce_fx="sum", sync_dist=True)

    def _d_step(self, fake: torch.Tensor, real: torch.Tensor, gen: torch.Generator, opt_d,
                negatives: torch.Tensor | None = None):
        """One D step on ``_d_loss``; returns the loss and the real, fake and negative logits, detached."""
        loss_d, *logits = self._d_loss(fake, real, gen, negatives)
        opt_d.zero_grad(set_to_none=True)
        self.manual_backward(loss_d)
        self._step_d(opt_d)
        return loss_d.detach(), *(x.detach() if x is not None else None for x in logits)

    def _d_loss(self, fake: torch.Tensor, real: torch.Tensor, gen: torch.Generator,
                negatives: torch.Tensor | None = None):
        """D's logistic loss on (fake, real), plus ``agent_negatives`` × the fake term on ``negatives``;
        (loss, real logits, fake logits, negative logits or None)."""
        logits_fake = self.D(self._augment(fake, gen)).float()
        logits_real = self.D(self._augment(real, gen)).float()
        loss_d = F.softplus(logits_fake).mean() + F.softplus(-logits_real).mean()
        logits_negative = None
        if negatives is not None:
            logits_negative = self.D(self._augment(negatives, gen)).float()
            loss_d = loss_d + self.hparams.agent_negatives * F.softplus(logits_negative).mean()
        return loss_d, logits_real, logits_fake, logits_negative

    def _agent_negatives(self, batch: dict) -> torch.Tensor | None:
        """The windows of the real batch that show agents, with the agents painted out, then (with
        ``agent_negative_specks``) the same shrunk to specks; None if no window shows an agent. From the
        batch when the data workers made them (``ShardDataModule``), else made here, on the host."""
        negatives = batch.get("negatives")
        if negatives is None:
            negatives = self._erase_here(batch["video"])
        return negatives if negatives.shape[0] else None

    def _erase_here(self, real: torch.Tensor) -> torch.Tensor:
        """``batch["negatives"]`` for a batch that does not carry them, as the data workers make them
        (a copy to the host and back)."""
        from torch.utils.data import default_collate

        from vgtraj.models.generator import uint8_to_pixels, videos_to_uint8
        from vgtraj.training.separability import gather_negatives, window_negatives

        windows = videos_to_uint8(real).permute(0, 2, 3, 4, 1).cpu().numpy()
        parts = [window_negatives(w, self.raster["palette"], self.hparams.agent_negative_specks) for w in windows]
        negatives = gather_negatives(default_collate(parts))["negatives"]
        return uint8_to_pixels(negatives.to(real.device)).to(real.dtype)

    def _r1_step(self, real: torch.Tensor, gen: torch.Generator, opt_d) -> torch.Tensor:
        """Lazy R1 through the augmentation, weighted by the interval; every D parameter takes part."""
        h = self.hparams
        real = real.detach().requires_grad_(True)
        logits = self.D(self._augment(real, gen)).float()
        (grad,) = torch.autograd.grad(logits.sum(), real, create_graph=True)
        penalty = grad.float().square().sum(dim=tuple(range(1, grad.ndim))).mean()
        loss = penalty * (h.r1_gamma / 2) * h.r1_interval + 0.0 * logits.sum()  # 0*: DDP sees all of D
        opt_d.zero_grad(set_to_none=True)
        self.manual_backward(loss)
        self._step_d(opt_d)
        return penalty.detach()
