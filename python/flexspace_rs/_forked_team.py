"""plan_many's own local processes on Linux: the caller and ``n - 1`` children
forked from it plan one batch together, each taking the next item that is
ready from a board in shared memory (:func:`run_together`; the report draws
its figures on it too).

Why not a :class:`concurrent.futures.ProcessPoolExecutor` (which
:func:`flexspace_rs.studies.local_executor` still gives, for callers that keep
a pool of their own): on a batch of plans of tens of milliseconds its fixed
costs are a tenth of the batch on 2 cores (BENCHMARKS.md, issue 17). It forks
``n`` workers while the caller sits idle, a third process that wakes for
every task, with a manager and a queue-feeder thread; each task's scenario is
pickled to a worker and its first plan there runs on a cold core; and its
shutdown waits for each worker's exit (the kernel tearing down an address
space of hundreds of MiB). Here the caller plans too, so that on 2 cores one
child is forked, not two; the children inherit the scenarios, the plan
arguments and the tree of warm starts by the fork, so that only a finished
item's answer crosses (its pipe); any process takes the next ready item
itself, from the board, without waiting for the caller, which may be planning
(a finished item makes its warm-start children ready, their seed written on
the board); and a finished batch lets its children exit on their own: each
is reaped when it has, here or when the next batch starts.

Which plan starts which is fixed by ``parents`` alone, as in
:func:`flexspace_rs.studies.plan_many`'s executor path; items are taken in
index order among those ready. Only for a caller that runs no other thread (a
fork copies the calling thread only): plan_many checks that before it forks.
"""

from __future__ import annotations

import atexit
import fcntl
import mmap
import multiprocessing
import os
import signal
import sys
import threading
from dataclasses import dataclass
from multiprocessing.connection import Connection, Pipe, wait
from typing import Any, Callable, Sequence

import numpy as np

#: An item's state on the board.
BLOCKED, READY, TAKEN, DONE = 0, 1, 2, 3

#: Children told to exit whose exit had not been seen when their batch ended:
#: reaped when the next batch starts (a zombie holds no memory, only its pid),
#: or waited for when this process exits (so that none outlives it).
_unreaped: set[int] = set()


@atexit.register
def _reap_at_exit() -> None:
    _reap(_unreaped, block=True)


_F_SETPIPE_SZ = 1031  # Linux: a pipe's buffer, raised so that a child rarely waits for the caller to read


class WorkerLost(Exception):
    """The process planning an item ended before it answered (killed, out of memory)."""


@dataclass(frozen=True)
class Seed:
    """What a warm start takes from a neighbour's plan (see
    :func:`flexspace_rs.studies.warm_kwargs`), as it crosses the board."""

    tf: float
    tf_bracket: tuple[float, float] | None
    coeffs: np.ndarray


def children_of(parents: Sequence[int | None]) -> dict[int, list[int]]:
    """Item -> the items that start from its plan (``parents[i] == item``), in index order."""
    children: dict[int, list[int]] = {}
    for i, p in enumerate(parents):
        if p is not None:
            children.setdefault(p, []).append(i)
    return children


class _Board:
    """The batch's state in an anonymous shared mapping made before the fork:
    each item's state and the process that took it, and the seed each
    finished item passes on to its warm-start children (its plan's, or,
    when it failed, the seed it was given). One lock guards it, held for a
    few array writes; a semaphore counts the items ready and not yet taken."""

    def __init__(self, parents: Sequence[int | None], seeds: Sequence[Any] | None, width: int) -> None:
        n = len(parents)
        self.n, self.width = n, width
        self.parents, self.seeds = list(parents), seeds
        self.children = children_of(parents)
        # state, taker, rows, cols, then closing and low | tf, bracket (2), coefficients
        ints, floats = 4 * n + 2, (3 + width) * n
        self._mem = mmap.mmap(-1, 8 * (ints + floats))
        iv = np.frombuffer(self._mem, dtype=np.int64, count=ints)
        fv = np.frombuffer(self._mem, dtype=np.float64, offset=8 * ints, count=floats)
        self.state, self.taker, self.rows, self.cols = iv[:4 * n].reshape(4, n)
        self.closing = iv[4 * n:4 * n + 1]  # 1 once the batch is over: a child that wakes exits
        self.low = iv[4 * n + 1:]  # no item below it is ready (a take scans from there, not from 0)
        self.tf, self.bracket = fv[:n], fv[n:3 * n].reshape(n, 2)
        self.coeffs = fv[3 * n:].reshape(n, width)
        self.rows[:] = -1  # no seed to pass on
        ctx = multiprocessing.get_context("fork")
        self.lock, self.ready = ctx.Lock(), ctx.Semaphore(0)
        for i, p in enumerate(parents):
            if p is None:
                self.state[i] = READY
                self.ready.release()

    def take(self, me: int) -> int | None:
        """The first ready item, now ``me``'s; None when none is ready."""
        with self.lock:
            for start in range(int(self.low[0]), self.n, 256):  # by chunks: the first ready is near the front
                ready = np.flatnonzero(self.state[start:start + 256] == READY)
                if ready.size:
                    i = start + int(ready[0])
                    self.state[i], self.taker[i] = TAKEN, me
                    self.low[0] = i + 1
                    return i
            self.low[0] = self.n
            return None

    def seed_for(self, i: int) -> Any:
        """Item i's warm start: what its parent passed on, else its own entry of ``seeds``."""
        p = self.parents[i]
        if p is not None and self.rows[p] >= 0:
            r, c = int(self.rows[p]), int(self.cols[p])
            b = self.bracket[p]
            return Seed(float(self.tf[p]), None if np.isnan(b[0]) else (float(b[0]), float(b[1])),
                        self.coeffs[p, :r * c].reshape(r, c).copy())
        return None if self.seeds is None else self.seeds[i]

    def finish(self, i: int, passed_on: Any) -> None:
        """Item i done: ``passed_on`` (a plan or seed, or None) written for its
        children, which become ready."""
        with self.lock:
            if passed_on is not None and i in self.children:  # a leaf passes nothing on
                c = np.asarray(passed_on.coeffs, dtype=float)
                c = c if c.ndim == 2 else c.reshape(-1, 1)
                if c.size > self.width:
                    raise RuntimeError(f"a seed of {c.size} coefficients exceeds the board's {self.width}")  # a bug
                self.coeffs[i, :c.size] = c.ravel()
                self.rows[i], self.cols[i] = c.shape
                self.tf[i] = float(passed_on.tf)
                self.bracket[i] = passed_on.tf_bracket if passed_on.tf_bracket else (np.nan, np.nan)
            self.state[i] = DONE
            for k in self.children.get(i, ()):
                self.state[k] = READY
                self.low[0] = min(int(self.low[0]), k)
                self.ready.release()

    def top_up(self) -> None:
        """Make the semaphore count every ready item again (a process lost
        between taking a count and an item would leave one unclaimed)."""
        with self.lock:
            missing = int(np.count_nonzero(self.state == READY)) - self.ready.get_value()
        for _ in range(max(0, missing)):
            self.ready.release()


def fork_is_safe() -> bool:
    """A fork copies the calling thread only: safe on Linux from a caller that runs no other."""
    return (sys.platform.startswith("linux") and "fork" in multiprocessing.get_all_start_methods()
            and threading.active_count() == 1)


def _reap(pids, block: bool = False) -> set[int]:
    """Those of ``pids`` still running (the others reaped)."""
    running = set()
    for pid in pids:
        try:
            done, _ = os.waitpid(pid, 0 if block else os.WNOHANG)
        except ChildProcessError:  # reaped already (someone's waitpid(-1))
            continue
        if done == 0:
            running.add(pid)
    return running


def _how_it_ended(pid: int) -> str:
    """Reap ``pid``, whose pipe closed (it is exiting); how it ended."""
    try:
        _, status = os.waitpid(pid, 0)
    except ChildProcessError:
        return "its exit status unknown"
    if os.WIFSIGNALED(status):
        return f"killed by {signal.Signals(os.WTERMSIG(status)).name}"
    return f"exit code {os.WEXITSTATUS(status)}"


def _plan_item(board: _Board, i: int, work: Callable[[int, Any], tuple]) -> tuple[bool, tuple]:
    """Plan item i here; (warm, result). Its seed passed on either way."""
    seed = board.seed_for(i)
    result = work(i, seed)  # (summary or None, failure or None, wall, cpu): never raises for a failed plan
    board.finish(i, result[0] if result[0] is not None else seed)
    return seed is not None, result


def _child(board: _Board, me: int, conn: Connection, work: Callable[[int, Any], tuple], caller: int) -> None:
    """A child's life: take ready items until the batch is over, each answer
    sent to the caller; never returns. Ctrl-C is the caller's (it kills the
    children); SIGTERM ends a child at once whatever the caller installed."""
    code = 0
    try:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
        while not board.closing[0]:
            if not board.ready.acquire(timeout=1.0):
                if os.getppid() != caller:  # the caller is gone: so is the batch
                    break
                continue
            i = board.take(me)
            if i is None:  # a wake-up: the batch is over, or a count topped up twice
                continue
            warm, result = _plan_item(board, i, work)
            try:
                conn.send((i, warm, result))
            except (OSError, EOFError):
                raise
            except Exception as e:  # noqa: BLE001 (an answer that does not pickle: still an answer)
                conn.send((i, warm, RuntimeError(f"its answer does not pickle: {e}")))
    except BaseException:  # noqa: BLE001
        code = 1
    finally:
        os._exit(code)  # never the caller's atexit handlers or buffers


def run_together(n: int, parents: Sequence[int | None], seeds: Sequence[Any] | None, width: int,
                  work: Callable[[int, Any], tuple], deliver: Callable[[int, bool, Any], None]) -> list[int]:
    """Run every item on this process and ``n - 1`` children forked from it.

    ``work(i, seed)`` runs item i from ``seed`` (for a plan: a warm start, or
    None: cold) and returns a tuple whose first entry is what the item passes
    on to its children (a plan's summary, or None: its own seed goes on);
    plan_many's returns (summary or None, failure or None, wall [s], cpu [s]),
    never raising for a failed plan. ``deliver(i, warm, result)`` is called here, in this process,
    once per item as its answer arrives: ``result`` is what ``work``
    returned, or an exception when the item has no answer (:class:`WorkerLost`:
    the child planning it ended). An exception ``deliver`` raises stops the
    batch and propagates; the children are killed. ``width``: the largest
    number of coefficients a seed holds. Returns the pids of the children
    that saw the batch through (fewer than ``n - 1`` if this system refused a
    fork or a child was lost: the other processes plan it all).
    """
    global _unreaped
    _unreaped = _reap(_unreaped)
    board = _Board(parents, seeds, max(1, width))
    for stream in (sys.stdout, sys.stderr):  # what the caller printed, not printed again by a child
        try:
            stream.flush()
        except (AttributeError, OSError, ValueError):
            pass
    me = os.getpid()
    kids: dict[Connection, tuple[int, int]] = {}  # the caller's end of each child's pipe -> (pid, slot)
    answered = np.zeros(board.n, dtype=bool)
    left = board.n  # items not yet answered

    def answer(i: int, warm: bool, result: Any) -> None:
        nonlocal left
        answered[i] = True
        left -= 1
        deliver(i, warm, result)

    def read(conn: Connection) -> None:
        """One message of a child: an answer, or its end (what it had taken and not answered: lost)."""
        try:
            i, warm, result = conn.recv()
        except (EOFError, OSError):
            pid, slot = kids.pop(conn)
            conn.close()
            lost = WorkerLost(f"the worker process planning it ended abruptly ({_how_it_ended(pid)})")
            for i in np.flatnonzero((board.taker == slot) & (board.state >= TAKEN) & ~answered):
                i = int(i)
                seed = board.seed_for(i)
                if board.state[i] == TAKEN:
                    board.finish(i, seed)  # its children start from its seed, as after a failure
                answer(i, seed is not None, lost)
            board.top_up()
            return
        answer(i, warm, result)

    try:
        for slot in range(1, n):
            try:
                theirs_r, theirs_w = Pipe(duplex=False)
            except OSError:  # out of file descriptors: the processes there are plan it
                break
            try:
                fcntl.fcntl(theirs_w.fileno(), _F_SETPIPE_SZ, 1 << 20)
            except OSError:  # above this system's pipe-max-size: the default buffer
                pass
            try:
                pid = os.fork()
            except OSError:  # no more processes here: the processes there are plan it
                theirs_r.close()
                theirs_w.close()
                break
            if pid == 0:
                theirs_r.close()
                for conn in kids:
                    conn.close()  # the other children's pipes
                _child(board, slot, theirs_w, work, me)
            theirs_w.close()
            kids[theirs_r] = (pid, slot)
        while left:
            for conn in wait(list(kids), timeout=0) if kids else ():
                read(conn)
            if board.ready.acquire(block=False):
                i = board.take(0)
                if i is not None:
                    answer(i, *_plan_item(board, i, work))
                continue
            if not left:
                break
            if not kids:  # nothing ready and nobody left to make anything ready (a bug)
                raise RuntimeError("run_together: items left, none ready, no worker left")
            for conn in wait(list(kids)):  # until a child answers or ends
                read(conn)
    except BaseException as e:
        if isinstance(e, KeyboardInterrupt):  # what the children finished is delivered (a sweep writes it)
            try:
                for conn in wait(list(kids), timeout=0):
                    while conn.poll():
                        read(conn)
            except BaseException:  # noqa: BLE001 (a second Ctrl-C, a callback's error: the first one wins)
                pass
        for pid, _ in kids.values():
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        raise
    finally:
        board.closing[0] = 1
        for _ in kids:
            board.ready.release()  # wakes each idle child, which sees the batch closed and exits
        for conn in kids:
            conn.close()
        pids = [pid for pid, _ in kids.values()]
        _unreaped |= _reap(pids)
    return pids
