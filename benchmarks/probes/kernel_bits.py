"""Whether this machine computes the learner's numbers bit for bit as another does.

    python -m benchmarks.probes.kernel_bits

Prints a digest of the actor's weights after five fp32 updates of the default DDPG config on
fixed data (2-link torque shapes, one torch thread), and of torch.tanh on a fixed grid, once
with the machine's own kernels and once under each setting that picks others: torch's own
kernels held to AVX2 (ATEN_CPU_CAPABILITY=avx2), MKL's (MKL_ENABLE_INSTRUCTIONS=AVX2), both,
and MKL told to give results independent of the thread count (MKL_CBWR=AUTO,STRICT). Each row
also says whether the networks' matrix products agree on one thread and on two
(agents.threads.counts_agree), which decides whether a run may change its count. Two machines
whose digests agree train the same curve from the same seed. Each setting runs in its own
process, since both libraries read them once, at load.
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys

from arm_mj.run.cli_support import OneLineParser, reports_errors

SETTINGS = {
    "this CPU's own kernels": {},
    "ATEN_CPU_CAPABILITY=avx2": {"ATEN_CPU_CAPABILITY": "avx2"},
    "MKL_ENABLE_INSTRUCTIONS=AVX2": {"MKL_ENABLE_INSTRUCTIONS": "AVX2"},
    "both": {"ATEN_CPU_CAPABILITY": "avx2", "MKL_ENABLE_INSTRUCTIONS": "AVX2"},
    "MKL_CBWR=AUTO,STRICT": {"MKL_CBWR": "AUTO,STRICT"},
}
UPDATES = 5


def digests() -> tuple[str, str, str, str]:
    """(torch's CPU capability, digest of the actor after UPDATES updates, digest of tanh on a grid,
    whether the products agree on one and two threads)."""
    import hashlib

    import numpy as np
    import torch

    from agents import DDPG, DDPGConfig, ReplayBuffer
    from agents.threads import counts_agree, layer_widths

    torch.set_num_threads(1)
    obs_dim, act_dim, rows = 13, 2, 10_000
    rng = np.random.default_rng(0)
    buffer = ReplayBuffer(rows, obs_dim, act_dim, seed=0)
    obs = rng.standard_normal((rows, obs_dim)).astype(np.float32)
    buffer.add_batch(obs, rng.uniform(-1, 1, (rows, act_dim)).astype(np.float32),
                     rng.standard_normal(rows).astype(np.float32), obs, np.zeros(rows, bool), np.zeros(rows, bool))
    cfg = DDPGConfig(bf16=False)
    agent = DDPG(obs_dim, -np.ones(act_dim), np.ones(act_dim), cfg, device="cpu", seed=0)
    for _ in range(UPDATES):
        agent.update(buffer.sample(cfg.batch_size, cfg.n_step, cfg.gamma))
    actor = hashlib.sha256(b"".join(t.numpy().tobytes() for t in agent.actor.state_dict().values())).hexdigest()
    tanh = hashlib.sha256(torch.tanh(torch.linspace(-3, 3, 100_001)).numpy().tobytes()).hexdigest()
    agree = counts_agree(2, cfg.batch_size, layer_widths(cfg, obs_dim, act_dim))
    return str(torch.backends.cpu.get_cpu_capability()), actor[:16], tanh[:16], "yes" if agree else "no"


@reports_errors
def main(argv=None) -> int:
    parser = OneLineParser(prog="python -m benchmarks.probes.kernel_bits", description=__doc__,
                           formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--one", action="store_true", help=argparse.SUPPRESS)  # a child: print this process's digests
    args = parser.parse_args(argv)
    if args.one:
        print(" ".join(digests()))
        return 0

    from arm_mj.run.machine import cpu_model

    print(f"{cpu_model()}; actor after {UPDATES} fp32 updates (default config, batch 4096, one thread), tanh on a grid\n")
    print("| kernels | torch's CPU capability | actor digest | tanh digest | actor as the CPU's own | 1 and 2 threads agree |")
    print("|---|---|---|---|---|---|")
    own = None
    for name, settings in SETTINGS.items():
        env = {k: v for k, v in os.environ.items() if k not in ("ATEN_CPU_CAPABILITY", "MKL_ENABLE_INSTRUCTIONS", "MKL_CBWR")}
        out = subprocess.run([sys.executable, "-m", "benchmarks.probes.kernel_bits", "--one"], env={**env, **settings, "OMP_NUM_THREADS": "1"},
                             capture_output=True, text=True, check=True).stdout.split()
        capability, actor, tanh, agree = out[-4:]
        own = own or actor
        print(f"| {name} | {capability} | `{actor}` | `{tanh}` | {'same' if actor == own else 'differs'} | {agree} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
