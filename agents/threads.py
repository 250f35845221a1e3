"""The learner's CPU thread count, picked while it trains by timing its own updates.

More threads speed the update up on an idle machine and slow it down by several times beside a
process that keeps a core busy (OpenMP waits on a thread the scheduler has taken away), and a
user's machine can change between the two mid-run, so no fixed count suits both. Where a DDPG
update gives the same numbers on any thread count, the count can change at any update without
changing what is learned, and this picks it by measurement. That holds only where the matrix
products do: some kernels split a batch sum between threads (MKL's fp32 weight gradients on
AVX-512 Xeons unless MKL_CBWR=AUTO,STRICT, oneDNN's bf16 first-layer weight gradients on AMD
CPUs with AVX512-BF16). `counts_agree` tells them apart, in the update's own precision, before a
run tunes.
"""
from __future__ import annotations

import collections
import statistics
import time
from typing import Callable, Sequence


class ThreadTuner:
    """Runs updates on the thread count that has been fastest lately.

    It starts on one thread, the count that never collapses. Each update is timed. Every
    `period` updates it times up to `probe_updates` on the other count; the faster median
    wins. A probe update twice as slow as the current median ends the probe at once, so
    trying a count that collapses costs one slow update. A probe that loses doubles the
    period (up to `max_period`); a win resets it. The other count is probed at once when
    the current one's recent median falls to a third slower than it was when chosen (a
    busy neighbour arrived).

    `set_threads` and `clock` are torch.set_num_threads and time.perf_counter unless
    given (tests give their own).
    """

    def __init__(self, max_threads: int, *, probe_updates: int = 4, first_period: int = 16,
                 max_period: int = 3200, recent: int = 8,
                 set_threads: Callable[[int], None] | None = None, clock: Callable[[], float] = time.perf_counter):
        if max_threads < 1:
            raise ValueError(f"max_threads must be >= 1, got {max_threads}")
        if set_threads is None:
            import torch

            set_threads = torch.set_num_threads
        self.counts = (1, max_threads) if max_threads > 1 else (1,)
        self.probe_updates, self.first_period, self.max_period, self.recent = \
            probe_updates, first_period, max_period, recent
        self._set_threads, self._clock = set_threads, clock
        self.current = self.counts[0]
        self.updates_on = {count: 0 for count in self.counts}
        """updates run on each thread count so far"""
        self._times = collections.deque(maxlen=recent)  # the current count's latest update times
        self._reference: float | None = None  # its median when it was chosen
        self._period = first_period
        self._since_probe = 0
        self._probe: list[float] | None = None  # the other count's times while probing
        self._started: float | None = None
        self._set_threads(self.current)

    @property
    def threads(self) -> int:
        """the thread count the next update runs on"""
        return self._other() if self._probe is not None else self.current

    def _other(self) -> int:
        return self.counts[1] if self.current == self.counts[0] else self.counts[0]

    def __enter__(self) -> "ThreadTuner":
        self._started = self._clock()
        return self

    def __exit__(self, *exc) -> None:
        elapsed = self._clock() - self._started
        self.updates_on[self.threads] += 1
        if len(self.counts) > 1:
            self._record(elapsed)

    def _record(self, elapsed: float) -> None:
        if self._probe is not None:
            self._probe.append(elapsed)
            if len(self._probe) >= self.probe_updates or elapsed > 2 * statistics.median(self._times):
                self._finish_probe()
            return
        self._times.append(elapsed)
        self._since_probe += 1
        if len(self._times) < self.recent:
            return
        now = statistics.median(self._times)
        if self._reference is None:
            self._reference = now
        slowed = now > 1.33 * self._reference
        if slowed or self._since_probe >= self._period:
            if slowed:
                self._period = self.first_period
            self._probe = []
            self._set_threads(self._other())

    def _finish_probe(self) -> None:
        probe, current = statistics.median(self._probe), statistics.median(self._times)
        self._probe = None
        self._since_probe = 0
        if probe < current:
            self.current = self._other()
            self._times.clear()
            self._reference = None
            self._period = self.first_period
        else:
            # The current count stays; what it runs at now is its new normal.
            self._reference = current
            self._period = min(2 * self._period, self.max_period)
        self._set_threads(self.current)


def layer_widths(cfg, obs_dim: int, act_dim: int) -> tuple[tuple[int, ...], tuple[int, ...]]:
    """The widths (input, hidden ..., output) of the actor and the critic of a DDPGConfig `cfg`,
    as counts_agree takes them."""
    return (obs_dim, *cfg.actor_hidden, act_dim), (obs_dim + act_dim, *cfg.critic_hidden, 1)


def _cancelling(batch: int, widths: tuple[int, int], gen, dtype):
    """Rows (x, g, g_signed) whose batch sums cancel: every row of x has its negation at another
    row, with the same row of g there, so g.T @ x sums to zero exactly, and g_signed's rows cancel
    the same way for its sum over the batch. Each partial sum a kernel forms is far from the
    total, so its rounding error is the result, and another order of the sum (a split between
    threads) shows in thousands of elements even in bf16, where on random rows the rounding to
    bf16 hides it."""
    import torch

    half, extra = divmod(batch, 2)
    x0, g0 = (torch.randn(half, width, generator=gen).to(dtype) for width in widths)
    tail = [torch.randn(extra, width, generator=gen).to(dtype) for width in widths]
    order = torch.randperm(batch, generator=gen)
    x = torch.cat([x0, -x0, tail[0]])[order]
    g = torch.cat([g0, g0, tail[1]])[order]
    g_signed = torch.cat([g0, -g0, tail[1]])[order]
    return x, g, g_signed


def counts_agree(max_threads: int, batch: int, chains: Sequence[Sequence[int]], bf16: bool = False) -> bool:
    """Whether this process's matrix products give the same bits on one thread and on
    `max_threads`, for every layer of the networks whose widths `chains` lists (input, hidden
    ..., output) at `batch` rows: the forward product, the input gradient, the weight gradient
    and the bias gradient, whose sums over the batch are what a kernel may split between threads.
    `bf16`: in the precision a bf16 update runs them in (bf16 operands, and oneDNN's fused
    forward where this torch has it), whose kernels may split other products than fp32's. Well
    under a second; the caller's thread count is restored."""
    import torch

    from agents import fused

    dtype = torch.bfloat16 if bf16 else torch.float32
    fused_forward = bf16 and fused.AVAILABLE
    before = torch.get_num_threads()
    gen = torch.Generator().manual_seed(0)
    products = []
    for widths in chains:
        for fan_in, fan_out in zip(widths[:-1], widths[1:]):
            x, w, b, g = (torch.randn(*shape, generator=gen).to(dtype)
                          for shape in ((batch, fan_in), (fan_out, fan_in), (fan_out,), (batch, fan_out)))
            pairs = _cancelling(batch, (fan_in, fan_out), gen, dtype)

            def layer(x=x, w=w, b=b, g=g, pairs=pairs):
                x_pairs, g_pairs, g_signed = pairs
                out = [torch.addmm(b, x, w.t()), g @ w, g_pairs.t() @ x_pairs, g_signed.sum(0)]
                if fused_forward:
                    with torch.no_grad():
                        out.append(fused._LinearPointwise.apply(x, w, b, True))
                return out

            products.append(layer)
    try:
        torch.set_num_threads(1)
        one = [f() for f in products]
        torch.set_num_threads(max_threads)
        return all(torch.equal(a, b) for want, f in zip(one, products) for a, b in zip(want, f()))
    finally:
        torch.set_num_threads(before)
