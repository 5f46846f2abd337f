"""Ctrl-C for the host loop: a flag set by SIGINT, and waits that notice it.

While a function decorated ``interruptible`` runs, SIGINT only sets a flag, and so
does a second one (``timeout -s INT`` and impatient hands send several): the answer,
one line with the resume command, comes from the first wait that notices it. The
loop waits for compilation, blocks and evaluations with ``wait_for`` and
``wait_ready``, which poll the work and raise ``Interrupted`` within ``POLL_S`` of the
signal; host work between the waits (metrics lines, evaluation files, checkpoint
saves) is never cut in half.
"""

from __future__ import annotations

import functools
import signal
import threading
import time
from collections.abc import Callable

import jax

POLL_S = 0.05


class Interrupted(Exception):
    """SIGINT arrived. ``saved``: the last chunk with a checkpoint (None: none);
    ``chunk``: the chunk that was running; ``chunks``: the run's total; ``partial``:
    env steps per seed of chunk ``saved + 1`` kept in a partial checkpoint."""

    def __init__(self, saved: int | None = None, chunk: int = 0, chunks: int = 0, partial: int = 0):
        super().__init__("interrupted")
        self.saved, self.chunk, self.chunks, self.partial = saved, chunk, chunks, partial


class _Flag:
    def __init__(self):
        self.set = False

    def check(self) -> None:
        if self.set:
            raise Interrupted()


_FLAG = _Flag()


def interruptible(fn: Callable) -> Callable:
    """``fn`` with SIGINT setting the flag while it runs (in the main thread; elsewhere,
    or nested, ``fn`` as it is)."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        main = threading.current_thread() is threading.main_thread()
        if not main or signal.getsignal(signal.SIGINT) is _handler:
            return fn(*args, **kwargs)
        previous = signal.signal(signal.SIGINT, _handler)
        _FLAG.set = False
        try:
            return fn(*args, **kwargs)
        finally:
            signal.signal(signal.SIGINT, previous)
            _FLAG.set = False

    return wrapper


def _handler(signum, frame):
    _FLAG.set = True


def check() -> None:
    """Raise ``Interrupted`` if SIGINT arrived."""
    _FLAG.check()


def wait_ready(tree) -> None:
    """Wait until every array of ``tree`` is computed, or raise ``Interrupted``."""
    leaves = [x for x in jax.tree.leaves(tree) if isinstance(x, jax.Array)]
    while True:
        _FLAG.check()
        if all(x.is_ready() for x in leaves):
            return
        time.sleep(POLL_S)


def wait_for(fn: Callable):
    """``fn()`` run in a daemon thread (compilation), or raise ``Interrupted``."""
    result: dict = {}

    def target():
        try:
            result["value"] = fn()
        except BaseException as e:  # noqa: BLE001 - re-raised in the caller's thread
            result["error"] = e

    thread = threading.Thread(target=target, daemon=True)
    thread.start()
    while thread.is_alive():
        _FLAG.check()
        thread.join(POLL_S)
    if "error" in result:
        raise result["error"]
    return result["value"]
