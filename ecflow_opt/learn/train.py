"""Training: AdamW with warm-up and cosine decay, an EMA of the weights, seeded, resumable.

Everything random is seeded: the epoch's sample order (``rng([seed, epoch])``), each sample's points and start
(:class:`~ecflow_opt.data.FlowTrainingSet`), and the diffusion timesteps and noise (a torch generator whose
state is checkpointed). A run interrupted and resumed from its last checkpoint therefore continues the same
loss curve. The output folder holds::

    train_state.pt   model, EMA, optimiser, generator, step, elapsed time (written atomically)
    loss.csv         step, loss, flow, image, lr, seconds, peak_rss_mb (mean over each logging interval)
    loss.png         the curves
    model.pt         the release: EMA weights, config, text encoder, displacement scale, training facts

``init`` starts a new run from a release's weights (a warm restart, or fine-tuning on other data): the model
and its EMA take the release's EMA weights; the optimiser, the schedule and the step count start afresh.

``nproc`` > 1 (or ``torchrun``) trains data-parallel (:mod:`ecflow_opt.learn.distributed`): each process loads and
runs its slice of every global batch, DDP averages the gradients, rank 0 writes the log, the checkpoints and the
release, in the same format; a resumed run may change the process count.
"""

from __future__ import annotations

import copy
import csv
import math
import os
import resource
import time
from pathlib import Path

import numpy as np
import torch

from ..data.store import open_dataset
from ..data.training import FlowTrainingSet
from ..errors import InvalidInputError
from ..validate import local_weights
from .checkpoint import atomic_save, init_chain, read_release, release_path, write_release
from .config import Config
from .distributed import Ranks, join_from_environment, launch, mean_over_ranks
from .model import FlowModel
from .schedule import CosineSchedule
from .text import make_text_encoder

_COLUMNS = ("step", "loss", "flow", "image", "lr", "seconds", "peak_rss_mb")


def displacement_scale(training_set: FlowTrainingSet) -> float:
    """RMS displacement of the normalised tracks from their first frame over the training episodes."""
    sq, n = 0.0, 0
    for ep in training_set.episodes:
        uv = ep.tracks[..., :2] / np.asarray(training_set.size, dtype=float) * 2.0
        d = uv - uv[:, :1]
        sq, n = sq + float((d**2).sum()), n + d.size
    return max(math.sqrt(sq / n), 1e-3)


def _lr_factor(step: int, cfg) -> float:
    if step < cfg.warmup:
        return (step + 1) / cfg.warmup
    progress = (step - cfg.warmup) / max(1, cfg.steps - cfg.warmup)
    return 0.1 + 0.9 * 0.5 * (1.0 + math.cos(math.pi * min(progress, 1.0)))


def _batch(ds: FlowTrainingSet, idx: np.ndarray, text: dict[str, torch.Tensor],
           device: torch.device) -> dict[str, torch.Tensor]:
    items = [ds[int(i)] for i in idx]
    batch = {"image": torch.stack([it["image"] for it in items]), "goal": torch.stack([it["goal"] for it in items]),
             "tracks": torch.stack([it["tracks"] for it in items]),
             "text": torch.stack([text[it["instruction"]] for it in items])}
    return {k: v.to(device) for k, v in batch.items()}


def _peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def train(data: str | Path, config: Config, out: str | Path, steps: int | None = None, progress: bool = True,
          episodes: list[str] | None = None, init: str | Path | None = None, threads: int | None = None,
          nproc: int = 1, device: str = "cpu") -> Path:
    """Train (or resume) into ``out``; returns the path of the released ``model.pt``.

    Args:
        data: a flow dataset (``ecflow data ...``).
        config: model and training configuration.
        out: output folder; a ``train_state.pt`` there is resumed when its config agrees.
        steps: stop after this many steps in total (default ``config.train.steps``), e.g. to interrupt a run.
        episodes: the dataset episodes to train on (default all).
        init: a released ``model.pt`` whose weights a new run starts from (its model config must be this
            config's); ignored when ``out`` holds a run to resume. The release records the chain of such
            starts with their SHA-256.
        threads: torch CPU threads for this run (default ``config.train.threads``): a setting of the machine,
            not of the recipe, so a run resumes under another count (e.g. 1 beside other work: two threads on
            two busy cores stall each other); per process.
        nproc: data-parallel processes on this machine (one GPU each on ``cuda``); the global batch
            (``config.train.batch_size``) is split evenly between them.
        device: ``cpu`` or ``cuda``.
    """
    if threads is not None and (int(threads) != threads or threads < 1):
        raise InvalidInputError(f"threads must be a positive integer, got {threads!r}")
    if int(nproc) != nproc or nproc < 1:
        raise InvalidInputError(f"nproc must be a positive integer, got {nproc!r}")
    Ranks(0, int(nproc)).rows(config.train.batch_size)  # refuses a batch that does not split evenly
    dev = _device(device)
    if nproc > 1:
        launch(_train_process, int(nproc), dev, data, config, out, steps, progress, episodes, init, threads, device)
        return release_path(Path(out))
    return _train_process(data, config, out, steps, progress, episodes, init, threads, device)


def _device(name: str) -> torch.device:
    if name not in ("cpu", "cuda"):
        raise InvalidInputError(f"device must be 'cpu' or 'cuda', got {name!r}")
    if name == "cuda" and not torch.cuda.is_available():
        raise InvalidInputError("device 'cuda' asked for, but torch sees no CUDA device")
    return torch.device(name)


def _train_process(data, config: Config, out, steps, progress: bool, episodes, init, threads, device: str) -> Path:
    """The training loop of one process (the only one, or one rank of a process group)."""
    from tqdm import tqdm

    cfg = config.train
    dev = _device(device)
    ranks = join_from_environment(dev)
    if dev.type == "cuda":
        dev = torch.device("cuda", int(os.environ.get("LOCAL_RANK", "0")))
        torch.cuda.set_device(dev)
    first, global_batch = ranks.rows(cfg.batch_size)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(cfg.threads if threads is None else int(threads))
    torch.manual_seed(cfg.seed)
    dataset, ds, encoder, text, model = _setup(data, config, episodes)
    state_path, log_path = out / "train_state.pt", out / "loss.csv"
    chain = _warm_start(model, config, init) if init is not None and not state_path.exists() else []
    run = _Run(model, config, dev, ranks)
    step, elapsed = 0, 0.0
    if state_path.exists():
        step, elapsed, chain = run.resume(state_path)
    if ranks.main:
        _truncate_log(log_path, step)
    total = cfg.steps if steps is None else min(int(steps), cfg.steps)
    per_epoch = max(1, len(ds) // cfg.batch_size)
    sums, count = dict.fromkeys(("loss", "flow", "image"), 0.0), 0
    bar = tqdm(total=total, initial=step, unit="step", desc="train", disable=not (progress and ranks.main))
    t_last = time.perf_counter()
    while step < total:
        epoch, k = divmod(step, per_epoch)
        ds.set_epoch(epoch)
        order = np.random.default_rng([cfg.seed, epoch]).permutation(len(ds))
        mine = order[k * global_batch + first : k * global_batch + first + global_batch // ranks.world]
        losses = run.step(_batch(ds, mine, text, dev), step, (first, global_batch))
        step += 1
        for key in sums:
            sums[key] += losses[key].item() if key in losses else 0.0
        count += 1
        bar.update()
        if step % cfg.log_every == 0 or step == total:
            now = time.perf_counter()
            elapsed, t_last = elapsed + now - t_last, now
            means = mean_over_ranks([sums[k] / count for k in sums], dev)
            if ranks.main:
                _append_log(log_path, [step, *means, run.opt.param_groups[0]["lr"], elapsed, _peak_rss_mb()])
            bar.set_postfix(loss=f"{means[0]:.4f}")
            sums, count = dict.fromkeys(sums, 0.0), 0
        if (step % cfg.checkpoint_every == 0 or step == total) and ranks.main:
            elapsed, t_last = elapsed + time.perf_counter() - t_last, time.perf_counter()
            run.save(state_path, step, elapsed, chain)
            plot_losses(log_path, out / "loss.png")
    bar.close()
    trained = {"steps": step, "seconds": elapsed, "init": chain[0] if chain else None, "init_chain": chain,
               "dataset": str(dataset.path), "episodes": [ep.name for ep in ds.episodes],
               "peak_rss_mb": _peak_rss_mb(), "processes": ranks.world, "device": dev.type}
    if not ranks.main:
        return release_path(out)
    return write_release(out / "model.pt", config.to_dict(), encoder, {k: v.cpu() for k, v in
                                                                      run.ema.state_dict().items()}, trained)


def _setup(data: str | Path, config: Config, episodes: list[str] | None):
    """The dataset, its training view, the text encoder and embeddings, and a fresh model."""
    cfg, mcfg = config.train, config.model
    dataset = open_dataset(data)
    if dataset.small_size != mcfg.image_size:
        raise InvalidInputError(f"the dataset's model copy is {dataset.small_size}, the config wants "
                                f"image_size {mcfg.image_size}")
    ds = FlowTrainingSet(dataset, mcfg.horizon, cfg.n_points, cfg.start, cfg.samples_per_episode, episodes, cfg.seed,
                         cfg.shift_px)
    encoder = make_text_encoder(mcfg.text_encoder)
    instructions = sorted({ep.instruction for ep in ds.episodes})
    text = dict(zip(instructions, torch.from_numpy(encoder(instructions)), strict=True))
    model = FlowModel(mcfg, encoder.dim, displacement_scale(ds))
    if mcfg.image_weights:
        weights = torch.load(local_weights(mcfg.image_weights, "image encoder"), weights_only=True, map_location="cpu")
        try:
            model.encoder.load_state_dict(weights)
        except (RuntimeError, TypeError) as exc:
            raise InvalidInputError(f"{mcfg.image_weights}: not weights of this image encoder ({exc})") from None
    return dataset, ds, encoder, text, model


def _warm_start(model: FlowModel, config: Config, init: str | Path) -> list[dict]:
    """Load a release's weights into ``model``; returns the chain of warm starts (see :func:`init_chain`)."""
    release = read_release(init)
    if release["config"]["model"] != config.to_dict()["model"]:
        raise InvalidInputError(f"{init} was trained with another model config; init needs the same model")
    model.load_state_dict(release["state_dict"])
    return init_chain(init, release)


class _Objective(torch.nn.Module):
    """The training losses as a module's forward, the call DDP wraps to average the gradients."""

    def __init__(self, model: FlowModel, schedule: CosineSchedule, generator: torch.Generator, goal_weight: float):
        super().__init__()
        self.model, self.schedule, self.generator, self.goal_weight = model, schedule, generator, goal_weight

    def forward(self, batch: dict[str, torch.Tensor], rows: tuple[int, int]) -> dict[str, torch.Tensor]:
        return self.model.losses(batch["image"], batch["text"], batch["tracks"], batch["goal"], self.schedule,
                                 self.generator, self.goal_weight, rows)


class _Run:
    """The optimiser state of a run: model, its EMA, AdamW (goal branch on its own learning rate), the
    diffusion noise generator (on the CPU, the same on every rank)."""

    def __init__(self, model: FlowModel, config: Config, device: torch.device, ranks: Ranks):
        cfg, mcfg = config.train, config.model
        model = model.to(device)
        self.model, self.config, self.device = model, config, device
        self.ema = copy.deepcopy(model).requires_grad_(False)
        goal_params = list(model.goal.parameters()) if mcfg.goal_branch else []
        ids = {id(p) for p in goal_params}
        groups = [{"params": [p for p in model.parameters() if id(p) not in ids], "lr": cfg.lr, "base_lr": cfg.lr}]
        if goal_params:
            groups.append({"params": goal_params, "lr": cfg.goal_lr, "base_lr": cfg.goal_lr})
        self.opt = torch.optim.AdamW(groups, weight_decay=cfg.weight_decay)
        self.gen = torch.Generator().manual_seed(cfg.seed)
        self.schedule = CosineSchedule(mcfg.diffusion_steps).to(device)
        self.objective = _Objective(model, self.schedule, self.gen, cfg.goal_loss_weight)
        if ranks.world > 1:
            from torch.nn.parallel import DistributedDataParallel

            self.objective = DistributedDataParallel(self.objective,
                                                     device_ids=[device.index] if device.type == "cuda" else None)

    def step(self, batch: dict[str, torch.Tensor], step: int, rows: tuple[int, int] | None = None
             ) -> dict[str, torch.Tensor]:
        """One optimiser step at learning-rate schedule position ``step`` on ``batch`` (rows ``rows`` of the
        global batch; default all of it), then the EMA update."""
        cfg = self.config.train
        for g in self.opt.param_groups:
            g["lr"] = g["base_lr"] * _lr_factor(step, cfg)
        n = batch["image"].shape[0]
        losses = self.objective(batch, rows or (0, n))
        self.opt.zero_grad(set_to_none=True)
        losses["loss"].backward()
        torch.nn.utils.clip_grad_norm_(self.model.parameters(), cfg.grad_clip)
        self.opt.step()
        decay = min(cfg.ema_decay, (1.0 + step) / (10.0 + step))
        with torch.no_grad():
            for pe, pm in zip(self.ema.parameters(), self.model.parameters(), strict=True):
                pe.lerp_(pm, 1.0 - decay)
        return losses

    def save(self, path: Path, step: int, elapsed: float, chain: list[dict]) -> None:
        atomic_save({"config": self.config.to_dict(), "model": self.model.state_dict(), "ema": self.ema.state_dict(),
                     "optimizer": self.opt.state_dict(), "generator": self.gen.get_state(), "step": step,
                     "seconds": elapsed, "init_chain": chain}, path)

    def resume(self, path: Path) -> tuple[int, float, list[dict]]:
        """Load a ``train_state.pt``; returns its step, elapsed seconds and warm-start chain."""
        state = torch.load(path, weights_only=False, map_location=self.device)
        if Config.from_dict(state["config"]).to_dict() != self.config.to_dict():  # older states lack new defaults
            raise InvalidInputError(f"{path} was written with another config; use another --out or remove it")
        self.model.load_state_dict(state["model"])
        self.ema.load_state_dict(state["ema"])
        self.opt.load_state_dict(state["optimizer"])
        self.gen.set_state(state["generator"].cpu())
        chain = state.get("init_chain")
        if chain is None:  # a state that recorded only its start
            chain = [state["init"]] if state.get("init") else []
        return state["step"], state["seconds"], chain


def _append_log(path: Path, row: list) -> None:
    new = not path.exists()
    with open(path, "a", newline="") as f:
        w = csv.writer(f)
        if new:
            w.writerow(_COLUMNS)
        w.writerow([row[0], *(f"{x:.6g}" for x in row[1:])])
        f.flush()
        os.fsync(f.fileno())


def _truncate_log(path: Path, step: int) -> None:
    """Drop log rows after ``step`` (written after the checkpoint a resumed run restarts from)."""
    if not path.exists():
        return
    rows = read_log(path)
    keep = [r for r in rows if r["step"] <= step]
    if len(keep) != len(rows):
        tmp = path.with_suffix(".csv.tmp")
        with open(tmp, "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(_COLUMNS)
            for r in keep:
                w.writerow([int(r["step"]), *(f"{r[c]:.6g}" for c in _COLUMNS[1:])])
        os.replace(tmp, path)


def read_log(path: str | Path) -> list[dict]:
    with open(path, newline="") as f:
        return [{k: (int(v) if k == "step" else float(v)) for k, v in row.items()} for row in csv.DictReader(f)]


def plot_losses(log: Path, png: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = read_log(log)
    if not rows:
        return
    steps = [r["step"] for r in rows]
    fig, ax = plt.subplots(figsize=(6, 3.5))
    for key, label in (("loss", "L = L_flow + λ L_image"), ("flow", "L_flow"), ("image", "L_image")):
        if any(r[key] for r in rows):
            ax.plot(steps, [r[key] for r in rows], label=label)
    ax.set_yscale("log")
    ax.set_xlabel("step")
    ax.set_ylabel("loss (v-prediction MSE)")
    ax.legend()
    ax.grid(alpha=0.3)
    fig.tight_layout()
    tmp = png.with_name(png.stem + ".tmp.png")
    fig.savefig(tmp, dpi=100)
    plt.close(fig)
    os.replace(tmp, png)
