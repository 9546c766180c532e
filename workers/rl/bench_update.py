"""Benchmark: the cost of one PPO update, fp32 against bf16 autocast, in the same run.

    python -m workers.rl.bench_update --batch 2048 --repeats 4

Builds the paper's policy (310 -> 600 -> 600, 3 Gaussians) twice, once per precision, on the
same random batch, and times `ppo_update` (all epochs, no KL limit) alternately, so that a
change in the machine's load hits both variants alike. bf16 pays only where the CPU has bf16
instructions (AVX512-BF16 or AMX); elsewhere torch emulates them. The last line is one JSON
object: seconds per update for each precision, the ratio bf16/fp32, the CPU's bf16 support
and the torch threads.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path
from typing import Any

BF16_CPU_FLAGS = ("avx512_bf16", "amx_bf16")  # /proc/cpuinfo flags of native bf16 math


def cpu_bf16_flags(cpuinfo: Path = Path("/proc/cpuinfo")) -> list[str]:
    """The native-bf16 flags this CPU reports ([] if none, or no /proc/cpuinfo)."""
    try:
        words = set(cpuinfo.read_text().split())
    except OSError:
        return []
    return [f for f in BF16_CPU_FLAGS if f in words]


def _setup(bf16: bool, batch: int, seed: int) -> tuple[Any, Any, Any, Any]:
    import torch

    from workers.rl import mixture
    from workers.rl.checkpoint import policy_from_config
    from workers.rl.config import TrainConfig
    from workers.rl.ppo import PPOBatch, PPOHyper

    config = TrainConfig(bf16_autocast=bf16, target_kl=None)
    torch.manual_seed(seed)
    policy = policy_from_config(config)
    optimizer = torch.optim.Adam(policy.parameters(), lr=config.learning_rate, eps=1e-5)
    gen = torch.Generator().manual_seed(seed)
    obs = torch.randn(batch, policy.obs_dim, generator=gen)
    with torch.no_grad():
        params = policy.mixture(obs)
        actions = mixture.sample(params, gen)
        logprobs = mixture.log_prob(params, actions)
    adv, ret, val = (torch.randn(batch, generator=gen) for _ in range(3))
    data = PPOBatch(obs, actions, logprobs, adv, ret, val)
    return policy, optimizer, data, PPOHyper.from_config(config)


def main(argv: list[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(prog="python -m workers.rl.bench_update", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)  # fmt: skip
    ap.add_argument("--batch", type=int, default=2048, help="transitions per update")
    ap.add_argument("--repeats", type=int, default=4, help="timed updates per precision")
    ap.add_argument("--threads", type=int, default=1, help="torch threads (the learner's 1)")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    if args.batch < 1 or args.repeats < 1 or args.threads < 1:
        ap.error("--batch, --repeats and --threads must be at least 1")

    import torch

    from workers.rl.ppo import ppo_update

    torch.set_num_threads(args.threads)
    setups = {bf16: _setup(bf16, args.batch, args.seed) for bf16 in (False, True)}
    gen = torch.Generator().manual_seed(args.seed)
    for policy, optimizer, data, hp in setups.values():
        ppo_update(policy, optimizer, data, hp, gen)  # warm-up: allocations, kernels
    seconds: dict[bool, list[float]] = {False: [], True: []}
    for rep in range(args.repeats):
        for bf16 in (True, False) if rep % 2 else (False, True):
            policy, optimizer, data, hp = setups[bf16]
            t0 = time.perf_counter()
            ppo_update(policy, optimizer, data, hp, gen)
            seconds[bf16].append(time.perf_counter() - t0)
    hp = setups[False][3]
    fp32, bf16 = statistics.median(seconds[False]), statistics.median(seconds[True])
    report = {
        "batch": args.batch,
        "epochs": hp.update_epochs,
        "minibatch": hp.minibatch_size,
        "threads": args.threads,
        "fp32_s": fp32,
        "bf16_s": bf16,
        "bf16_over_fp32": bf16 / fp32,
        "fp32_runs_s": seconds[False],
        "bf16_runs_s": seconds[True],
        "cpu_bf16_flags": cpu_bf16_flags(),
        "torch_cpu_capability": torch.backends.cpu.get_cpu_capability(),
    }
    print(f"update of {args.batch} x {hp.update_epochs} epochs: fp32 {fp32:.2f} s, "
          f"bf16 {bf16:.2f} s (bf16/fp32 {bf16 / fp32:.2f})")  # fmt: skip
    print(json.dumps(report))
    return report


if __name__ == "__main__":
    main()
