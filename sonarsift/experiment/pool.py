"""Worker pools of the experiment commands (``bench``, ``calibrate``): local processes or Ray.

Workers are spawned, never forked (a forked child would inherit any GL
context of the parent and deadlock on it), run one thread per numeric
library (so W workers use W cores), and end with the process that started
them, even when it is killed.
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Sequence

__all__ = ["THREAD_VARS", "die_with_parent", "init_worker", "one_thread_env", "run_local",
           "run_ray"]

#: Environment variables that set the thread counts of BLAS, OpenMP and numba.
THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
               "NUMBA_NUM_THREADS", "LP_NUM_THREADS")
#: ``prctl`` option: the signal a process gets when its parent dies (linux/prctl.h).
_PR_SET_PDEATHSIG = 1


def init_worker() -> None:
    """Worker set-up: one thread per library, so W workers use W cores."""
    for var in THREAD_VARS:
        os.environ[var] = "1"
    try:
        import cv2

        cv2.setNumThreads(1)
    except ImportError:  # pragma: no cover - cv2 is a dependency
        pass


def die_with_parent(parent_pid: int, *, use_prctl: bool = True, poll_s: float = 0.5) -> None:
    """Make this process end when ``parent_pid``, its parent, does (even by SIGKILL).

    A killed parent never shuts its pool down, and an idle pool worker waits
    on its task queue for ever. On Linux the kernel sends this process SIGKILL
    when its parent dies (``prctl(PR_SET_PDEATHSIG)``); everywhere a daemon
    thread also checks every ``poll_s`` seconds whether ``os.getppid()`` is
    still ``parent_pid`` (an orphan is adopted by another process) and ends
    the process if not. A parent that died before this call is caught too.

    Parameters
    ----------
    parent_pid : int
        The process id of the parent when this process was started.
    use_prctl : bool, default True
        Ask the Linux kernel as well (ignored elsewhere).
    poll_s : float, default 0.5
        Seconds between the thread's checks (> 0).
    """
    if not poll_s > 0:
        raise ValueError(f"poll_s must be > 0, got {poll_s!r}")
    if use_prctl and sys.platform.startswith("linux"):
        import ctypes

        with contextlib.suppress(OSError, AttributeError):
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)

    def orphaned() -> bool:
        return os.getppid() != parent_pid

    if orphaned():
        os._exit(1)

    def watch() -> None:
        while not orphaned():
            time.sleep(poll_s)
        os._exit(1)

    threading.Thread(target=watch, name="die-with-parent", daemon=True).start()


def _init_local_worker(parent_pid: int) -> None:
    """Set up a local pool worker: one thread per library, and end with the parent."""
    die_with_parent(parent_pid)
    init_worker()


def run_local(fn: Callable[[dict], dict], tasks: Sequence[dict], workers: int,
              on_done: Callable[[dict], None], progress: bool, *, desc: str = "tasks") -> None:
    """Run ``fn`` on every task in ``workers`` spawned processes; ``on_done`` gets each result."""
    import multiprocessing as mp
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

    from tqdm import tqdm

    # Spawn, never fork: a forked child would inherit any GL context of the parent
    # (and deadlock on it). Spawned workers inherit the environment, which BLAS and
    # numba read when they load: one thread per library each. The pool starts its
    # workers as tasks are submitted, all inside the block that sets it.
    ctx = mp.get_context("spawn")
    bar = tqdm(total=len(tasks), desc=desc, unit="task", disable=None if progress else True)
    try:
        with one_thread_env():
            pool = ProcessPoolExecutor(max_workers=workers, mp_context=ctx,
                                       initializer=_init_local_worker, initargs=(os.getpid(),))
            try:
                pending = {pool.submit(fn, t) for t in tasks}
                while pending:
                    finished, pending = wait(pending, return_when=FIRST_COMPLETED)
                    for fut in finished:
                        on_done(fut.result())
                        bar.update(1)
            except BaseException:
                pool.shutdown(wait=False, cancel_futures=True)
                raise
            pool.shutdown(wait=True)
    finally:
        bar.close()


@contextlib.contextmanager
def one_thread_env():
    """Set the thread-count variables to 1 for the block, then restore them."""
    saved = {var: os.environ.get(var) for var in THREAD_VARS}
    os.environ.update({var: "1" for var in THREAD_VARS})
    try:
        yield
    finally:
        for var, value in saved.items():
            if value is None:
                os.environ.pop(var, None)
            else:
                os.environ[var] = value


def run_ray(fn: Callable[[dict], dict], tasks: Sequence[dict], workers: int,
            address: str | None, on_done: Callable[[dict], None], progress: bool, *,
            desc: str = "tasks") -> None:
    """As :func:`run_local`, on a Ray cluster (``address``) or a local Ray."""
    try:
        import ray
    except ImportError:
        raise ValueError("--backend ray needs Ray: pip install 'sonarsift[ray]'") from None
    from tqdm import tqdm

    env = {var: "1" for var in THREAD_VARS}
    started = False
    if not ray.is_initialized():
        kwargs = {"runtime_env": {"env_vars": env}, "include_dashboard": False,
                  "log_to_driver": False}
        if address:
            ray.init(address=address, **kwargs)
        else:
            ray.init(num_cpus=workers, **kwargs)
        started = True
    try:
        remote = ray.remote(num_cpus=1)(fn)
        refs = [remote.remote(t) for t in tasks]
        bar = tqdm(total=len(tasks), desc=f"{desc} (ray)", unit="task",
                   disable=None if progress else True)
        try:
            while refs:
                ready, refs = ray.wait(refs, num_returns=1)
                for ref in ready:
                    on_done(ray.get(ref))
                    bar.update(1)
        finally:
            bar.close()
    finally:
        if started:
            ray.shutdown()
