"""Inference and training-step time, parameter counts and peak memory of the GEM models and baselines.

    python benchmarks/bench_models.py                    # 320 x 160, batch 8, 1 and 2 threads
    python benchmarks/bench_models.py --no-baselines --threads 1 --repeats 5

Goals on 2 CPU cores: one action (pick + place inference, batch 1) <= 0.3 s; one
training step at batch 8 <= 0.5 s. The training step timed is exactly what the trainer runs:
``logits`` of pick and place (native resolution), ``action_map_loss`` on both, backward, Adam.

The cores are shared with other jobs, so every row gives wall and CPU time (``process_time``, all
threads of this process) and the 1-minute load average when it started. CPU time on 1 thread is
the honest figure on a loaded machine; with 2 threads it adds the workers' time (wall ~ CPU / 2 on
idle cores). Each model runs in its own fresh process, so its peak RSS is its own. Denormals are
flushed, as the trainer should (``action_map_loss``). Prints only; nothing here asserts a time.
"""
from __future__ import annotations

import argparse
import concurrent.futures
import multiprocessing
import os
import resource
import statistics
import time

import torch
import torch.nn.functional as F

from gem_lite.models import (BaselineConfig, CLIPortPick, CLIPortPlace, PickModule, PlaceModule, TransporterLanPick,
                             TransporterLanPlace, action_map_loss, decode_action)
from gem_lite.perception.geometry import DEFAULT_GRID

MODELS = {
    "GEM": lambda: (PickModule(), PlaceModule()),
    "Transporter-Lan": lambda: (TransporterLanPick(BaselineConfig()), TransporterLanPlace(BaselineConfig())),
    "CLIPort": lambda: (CLIPortPick(BaselineConfig()), CLIPortPlace(BaselineConfig())),
}


def timed(fn, repeats: int) -> tuple[float, float]:
    """Median (wall, CPU) seconds of ``repeats`` calls after one warm-up call."""
    fn()
    wall, cpu = [], []
    for _ in range(repeats):
        w, c = time.perf_counter(), time.process_time()
        fn()
        wall.append(time.perf_counter() - w)
        cpu.append(time.process_time() - c)
    return statistics.median(wall), statistics.median(cpu)


def make_inputs(B: int, H: int, W: int, D: int, n: int, seed: int = 0) -> dict:
    """Random inputs and demonstration labels: full-resolution pixels (row, col) and bins."""
    g = torch.Generator().manual_seed(seed)
    pixels = lambda: torch.stack([torch.randint(0, H, (B,), generator=g), torch.randint(0, W, (B,), generator=g)], 1)
    return dict(rgbd=torch.rand(B, 4, H, W, generator=g), text=F.normalize(torch.randn(B, D, generator=g), dim=-1),
                relevancy=torch.rand(B, H, W, generator=g), clip_grid=torch.randn(B, D, 10, 5, generator=g),
                pick_uv=pixels(), place_uv=pixels(), pick_bin=torch.randint(0, n, (B,), generator=g),
                place_bin=torch.randint(0, n, (B,), generator=g))


def third_input(model, x: dict):
    """GEM and Transporter take the relevancy map third, CLIPort the dense CLIP grid."""
    return x["clip_grid"] if isinstance(model, (CLIPortPick, CLIPortPlace)) else x["relevancy"]


def act(pick, place, x: dict) -> None:
    """One action: upsampled pick map -> argmax -> upsampled place map at that pick pixel -> argmax."""
    with torch.no_grad():
        u, v, _ = decode_action(pick(x["rgbd"], x["text"], third_input(pick, x)))
        decode_action(place(x["rgbd"], x["text"], third_input(place, x), torch.stack([u, v], 1)))


def train_step(pick, place, optimiser, x: dict) -> None:
    """Native logits of both modules, ``action_map_loss`` on each, backward, Adam step."""
    s = pick.config.map_stride
    pick_logits = pick.logits(x["rgbd"], x["text"], third_input(pick, x))  # (B, n_pick, H/s, W/s)
    place_logits = place.logits(x["rgbd"], x["text"], third_input(place, x), x["pick_uv"])  # (B, n, H/s, W/s)
    pick_bin = x["pick_bin"] % pick_logits.shape[1]  # the baselines have a single pick bin
    loss = (action_map_loss(pick_logits, x["pick_uv"], pick_bin, s)
            + action_map_loss(place_logits, x["place_uv"], x["place_bin"], s))
    optimiser.zero_grad()
    loss.backward()
    optimiser.step()


def peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # Linux reports KiB


def bench(name: str, threads: list[int], batch: int, repeats: int) -> list[dict]:
    """All rows of one model, in the calling (fresh) process."""
    torch.manual_seed(0)
    torch.set_flush_denormal(True)  # sharp softmax tails underflow: denormal maths is 30-40x slower
    pick, place = MODELS[name]()
    H, W = DEFAULT_GRID.shape
    n, D = place.config.n_rotations, pick.config.text_dim
    one, many = make_inputs(1, H, W, D, n), make_inputs(batch, H, W, D, n, seed=1)
    optimiser = torch.optim.Adam(list(pick.parameters()) + list(place.parameters()), lr=1e-4)
    params = lambda m: sum(p.numel() for p in m.parameters())
    rows = []
    for t in threads:
        torch.set_num_threads(t)
        load = os.getloadavg()[0]
        act_t = timed(lambda: act(pick, place, one), repeats)
        train_t = timed(lambda: train_step(pick, place, optimiser, many), repeats)
        rows.append(dict(model=name, threads=t, load=load, act=act_t, train=train_t, pick=params(pick),
                         place=params(place), rss=peak_rss_mb()))
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--threads", type=int, nargs="+", default=[1, 2], help="torch CPU thread counts to time")
    parser.add_argument("--batch", type=int, default=8, help="training batch size")
    parser.add_argument("--repeats", type=int, default=3, help="timed repetitions after one warm-up")
    parser.add_argument("--no-baselines", action="store_true", help="only the GEM modules")
    args = parser.parse_args()
    c, q = PickModule().config, PlaceModule().config
    print(f"torch {torch.__version__}, grid {DEFAULT_GRID.shape}, batch {args.batch}, median of {args.repeats}, "
          f"{os.cpu_count()} CPUs visible")
    print(f"GEM defaults: pick n={c.n_rotations} k={c.kernel_size} C={c.feature_channels} | place n={q.n_rotations} "
          f"k={q.crop_size} C={q.feature_channels} | UNet {c.unet_widths} | map stride {c.map_stride}")
    header = (f"{'model':16s} {'thr':>3s} {'load':>5s} | {'action wall':>11s} {'cpu':>6s} | {'train wall':>10s} "
              f"{'cpu':>6s} | {'params pick':>11s} {'place':>8s} | {'peak RSS MB':>11s}")
    print(header + "\n" + "-" * len(header))
    names = ["GEM"] if args.no_baselines else list(MODELS)
    spawn = multiprocessing.get_context("spawn")  # a fresh process per model: its own peak RSS
    for name in names:
        with concurrent.futures.ProcessPoolExecutor(1, mp_context=spawn) as pool:
            rows = pool.submit(bench, name, args.threads, args.batch, args.repeats).result()
        for r in rows:
            print(f"{r['model']:16s} {r['threads']:3d} {r['load']:5.2f} | {r['act'][0]:9.3f} s {r['act'][1]:6.3f} | "
                  f"{r['train'][0]:8.3f} s {r['train'][1]:6.3f} | {r['pick']:11,d} {r['place']:8,d} | {r['rss']:11.0f}")
    print(f"goals (2 cores): action <= 0.3 s, train step <= 0.5 s; load average after "
          f"{os.getloadavg()[0]:.2f} (1 min), {os.getloadavg()[1]:.2f} (5 min)")


if __name__ == "__main__":
    main()
