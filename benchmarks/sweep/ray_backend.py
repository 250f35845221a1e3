"""The Ray back-end of the sweep: each cell a Ray task, on a cluster or on a Ray started
for the sweep. Ray itself is imported only for --backend ray, so nothing else needs it.

A task asks for the one CPU a cell trains on (and the GPUs it was given), so Ray packs
the cluster. A task whose worker died (killed, out of memory, its node lost) is run
again and resumes from the cell's last checkpoint; an error raised in a cell is not
retried, it would only repeat.
"""

from __future__ import annotations

import contextlib
import os
import socket

from benchmarks.sweep.cells import BackendError, Tally, attempt

MAX_RETRIES = 3
"""times Ray runs a cell again after its worker died"""
INSTALL = 'pip install -e ".[ray]"'
WAIT_S = 10.0
"""how often the progress line (its ETA) is redrawn while no cell finishes"""
CONNECT_TIMEOUT_S = 5.0


def _import_ray():
    try:
        import ray
    except ImportError:
        raise BackendError(f"--backend ray needs Ray, which is not installed here; {INSTALL}") from None
    return ray


def check(address: str | None) -> None:
    """Fail in seconds if Ray is missing or nothing answers at `address`: ray.init would
    wait minutes on an address where no cluster runs."""
    _import_ray()
    if address is None or address == "auto":
        return  # a Ray of our own, or the one `ray start` left on this node (ray.init fails at once without)
    host, colon, port = address.removeprefix("ray://").rpartition(":")
    if not colon or not host or not port.isdigit():
        raise BackendError(f"--address {address!r} is not HOST:PORT, ray://HOST:PORT or auto; give the address "
                           f"that `ray start --head` printed")
    try:
        socket.create_connection((host, int(port)), timeout=CONNECT_TIMEOUT_S).close()
    except OSError as err:
        raise BackendError(f"no Ray cluster answers at {address} ({err.strerror or err}); start one there with "
                           f"`ray start --head`, or drop --address to start a Ray on this machine") from None


@contextlib.contextmanager
def _session(ray, started: bool):
    try:
        yield
    finally:
        if started:
            ray.shutdown()


def connect(address: str | None, jobs: int | None):
    """A context manager holding the connection the cells run on: this process's own if it
    is already connected, else the cluster at `address`, else a Ray of `jobs` CPUs (default:
    the core count) started here and stopped when the sweep ends."""
    check(address)
    ray = _import_ray()
    if ray.is_initialized():
        return _session(ray, started=False)
    if address is None:
        # A Ray of our own reports nothing to Ray's usage statistics unless the user said so.
        os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
        ray.init(address="local", num_cpus=max(1, jobs or os.cpu_count() or 1), include_dashboard=False)
    else:
        try:
            ray.init(address=address)
        except ConnectionError as err:
            raise BackendError(f"cannot join a Ray cluster at --address {address} ({str(err).splitlines()[0]}); "
                               f"start one with `ray start --head`, or drop --address to start a Ray on this "
                               f"machine") from None
    return _session(ray, started=True)


def _attempt_on_ray(worker, item):
    import ray

    if not ray.get_gpu_ids():
        # Ray leaves CUDA_VISIBLE_DEVICES alone for a task that asked for no GPU: hidden here,
        # or a cell whose learner picks cuda when it sees one would take a GPU given to another.
        os.environ["CUDA_VISIBLE_DEVICES"] = ""
    return attempt(worker, item)


def _capacity(ray, gpus_per_cell: float) -> int:
    """Cells the cluster can run at once now: read again as cells finish, so nodes that join count."""
    total = ray.cluster_resources()
    fits = int(total.get("CPU", 0))
    if gpus_per_cell:
        fits = min(fits, int(total.get("GPU", 0) / gpus_per_cell))
    return max(1, fits)  # one waits in Ray's queue for a node to join


def _cause(err: Exception) -> str:
    """One line of Ray's error, which runs to a page."""
    first = next((line.strip() for line in str(err).splitlines() if line.strip()), "")
    return f"{type(err).__name__} (a dead worker's cell is retried {MAX_RETRIES} times): {first[:300]}"


def run(tally: Tally, worker, jobs: int | None, gpus_per_cell: float) -> None:
    """Run the tally's pending cells as Ray tasks, `jobs` (default: as many as fit the cluster)
    in flight at once, so that those in flight are those running."""
    ray = _import_ray()
    # max_calls=1: a fresh worker process for each cell, as the local pool's one cell per process.
    task = ray.remote(num_cpus=1, num_gpus=gpus_per_cell, max_retries=MAX_RETRIES, max_calls=1)(_attempt_on_ray)
    queue, flying = list(tally.pending), {}
    try:
        while queue or flying:
            room = max(1, jobs or _capacity(ray, gpus_per_cell)) - len(flying)
            while queue and room > 0:
                position = queue.pop(0)
                flying[task.remote(worker, tally.item(position))] = position
                room -= 1
            tally.running(len(flying))
            ready, _ = ray.wait(list(flying), num_returns=1, timeout=WAIT_S)
            for ref in ready:
                position = flying.pop(ref)
                try:
                    outcome = ray.get(ref)
                except ray.exceptions.RayError as err:  # its worker died more often than it was retried
                    outcome = (False, _cause(err))
                tally.record(position, outcome)
                tally.running(len(flying))
    finally:
        # The driver stopped (Ctrl-C, an error): its cells stop too, and resume from their
        # checkpoints when it runs again.
        for ref in flying:
            ray.cancel(ref, force=True)
