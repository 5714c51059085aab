"""plan_many's own local processes (flexspace_rs._forked_team): the caller and
forked children plan one batch from a shared board. The serial results bit for
bit, warm starts passed on as the executor path passes them, a lost child that
item's failure alone, and no child left behind however a batch ends."""

import os
import signal
import subprocess
import sys
import textwrap
import threading
import time
from dataclasses import dataclass

import numpy as np
import pytest

import flexspace_rs as fs
from flexspace_rs import _forked_team as team
from flexspace_rs import studies

pytestmark = [pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the forked team is used on Linux only"),
              pytest.mark.usefixtures("no_hang")]

DEG = np.pi / 180.0


def _running(pid: int) -> bool:
    """True while ``pid`` runs (a zombie has ended)."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except FileNotFoundError:
        return False


def _ended(pids, timeout: float = 20.0) -> bool:
    end = time.monotonic() + timeout
    while any(_running(p) for p in pids):
        if time.monotonic() > end:
            return False
        time.sleep(0.01)
    return True


def _children() -> list[int]:
    """This process's running children."""
    me, out = str(os.getpid()), []
    for d in os.listdir("/proc"):
        if d.isdigit():
            try:
                with open(f"/proc/{d}/stat") as f:
                    fields = f.read().rsplit(")", 1)[1].split()
            except (FileNotFoundError, ProcessLookupError):
                continue
            if fields[1] == me and fields[0] != "Z":
                out.append(int(d))
    return out


@dataclass(frozen=True)
class Plan:  # what work() passes on: a plan's tf, bracket and coefficients
    tf: float
    tf_bracket: tuple[float, float] | None
    coeffs: np.ndarray


def _fake_work(fail=()):
    """work(i, seed) for run_together: item i's "plan" has tf = i (None for
    the items of ``fail``); its failure slot carries the seed it was given."""
    def work(i, seed):
        plan = None if i in fail else Plan(float(i), (i - 0.5, i + 0.5), np.full((2, 2), float(i)))
        return plan, ("seed", None if seed is None else (seed.tf, seed.tf_bracket, seed.coeffs.tolist())), 0.0, 0.0
    return work


def _slow_in_the_children(seconds):
    """work() that takes ``seconds`` in a child and no time in the caller."""
    caller = os.getpid()

    def work(i, seed):
        if os.getpid() != caller:
            time.sleep(seconds)
        return _fake_work()(i, seed)
    return work


def _collect(got):
    def deliver(i, warm, result):
        assert i not in got, "delivered twice"
        got[i] = (warm, result)
    return deliver


def test_plan_many_on_the_team_gives_the_serial_results_bit_for_bit(monkeypatch):
    s = fs.Scenario.paper()
    batch = [s.replace(yf=(30 * DEG, 140 * DEG)), s.replace(eps_v=(0.042, 0.015, 0.01)), s,
             s.replace(yf=(35 * DEG, 140 * DEG))]
    serial = fs.plan_many(batch, workers=1, progress=False)
    monkeypatch.setattr(studies, "fork_is_safe", lambda: True)  # whatever thread pytest runs
    forked = []
    monkeypatch.setattr(studies, "run_together", lambda *a: forked.extend(team.run_together(*a)) or forked)
    seen = []
    out = fs.plan_many(batch, workers=2, progress=False, on_outcome=seen.append)
    assert len(forked) == 1  # 2 processes: this one and one child
    assert sorted(o.index for o in seen) == [0, 1, 2, 3] and [o.index for o in out] == [0, 1, 2, 3]
    assert [o.ok for o in out] == [True, False, True, True]
    assert out[1].error.type == "InfeasibleError" and out[1].error.message == serial[1].error.message
    for a, b in zip(out, serial):
        if a.ok:
            assert a.plan.tf == b.plan.tf and np.array_equal(a.plan.coeffs, b.plan.coeffs)
            assert a.plan.evaluations == b.plan.evaluations and a.plan.active == b.plan.active
            assert a.wall_time > 0 and not a.warm
    assert _ended(forked)


def test_a_tree_of_warm_starts_on_the_team_is_the_serial_tree(monkeypatch):
    s = fs.Scenario.paper()
    grid = [s.replace(yf=((30 + 5 * i) * DEG, 140 * DEG)) for i in range(3)]
    parents = [None, 0, 0]
    serial = fs.plan_many(grid, workers=1, progress=False, warm_start=True, parents=parents)
    monkeypatch.setattr(studies, "fork_is_safe", lambda: True)
    out = fs.plan_many(grid, workers=2, progress=False, warm_start=True, parents=parents)
    assert [o.warm for o in out] == [False, True, True]
    assert [o.plan.tf for o in out] == [o.plan.tf for o in serial]
    assert [o.plan.evaluations for o in out] == [o.plan.evaluations for o in serial]


def test_each_item_starts_from_its_parent_or_its_own_seed_and_a_failure_passes_its_seed_on():
    # 0 -> 1 -> 3, 0 -> 2 (fails) -> 4, 5 alone with a seed of its own, 6 alone and cold
    parents = [None, 0, 0, 1, 2, None, None]
    seeds = [None, None, None, None, None, Plan(50.0, None, np.ones((3, 2))), None]
    got = {}
    pids = team.run_together(2, parents, seeds, 6, _fake_work(fail={2}), _collect(got))
    seed_of = {i: got[i][1][1][1] for i in range(7)}
    assert seed_of[0] is None and seed_of[6] is None
    assert seed_of[1] == (0.0, (-0.5, 0.5), [[0.0, 0.0], [0.0, 0.0]]) == seed_of[2]
    assert seed_of[3] == (1.0, (0.5, 1.5), [[1.0, 1.0], [1.0, 1.0]])
    assert seed_of[4] == seed_of[2]  # item 2 failed: its own seed goes on
    assert seed_of[5] == (50.0, None, np.ones((3, 2)).tolist())
    assert [got[i][0] for i in range(7)] == [False, True, True, True, True, True, False]
    assert got[2][1][0] is None and got[4][1][0].tf == 4.0
    assert _ended(pids)


def test_three_processes_plan_a_random_tree_of_2000_items_each_once_from_its_parent():
    rng = np.random.default_rng(7)
    parents = [None] + [None if rng.random() < 0.05 else int(rng.integers(0, i)) for i in range(1, 2000)]
    got = {}
    pids = team.run_together(3, parents, None, 4, _fake_work(fail={5, 50, 500}), _collect(got))
    assert sorted(got) == list(range(2000)) and len(pids) == 2

    def passed_on(i):  # what item i gives its children: its plan's tf, or (failed) its own seed's
        return float(i) if i not in {5, 50, 500} else seed_tf(i)

    def seed_tf(i):
        p = parents[i]
        return None if p is None else passed_on(p)

    for i, (warm, result) in got.items():
        seed = result[1][1]
        assert (seed[0] if seed else None) == seed_tf(i) and warm == (seed is not None), i


def test_a_child_that_dies_fails_the_item_it_was_planning_alone():
    caller = os.getpid()

    def work(i, seed):
        if os.getpid() != caller:
            os._exit(7)  # the child dies on the first item it takes
        time.sleep(0.05)  # the caller slow enough that the child takes one
        return _fake_work()(i, seed)

    got = {}
    team.run_together(2, [None, 0, None, None, None], None, 4, work, _collect(got))
    lost = [i for i, (_, r) in got.items() if isinstance(r, team.WorkerLost)]
    assert sorted(got) == [0, 1, 2, 3, 4] and len(lost) == 1
    assert "ended abruptly (exit code 7)" in str(got[lost[0]][1])
    assert all(got[i][1][0].tf == i for i in got if i not in lost)
    if lost == [0]:
        assert not got[1][0]  # its child planned cold: item 0 had no seed to pass on


def test_a_finished_batch_s_children_exit_on_their_own_and_the_next_batch_reaps_them():
    pids = team.run_together(3, [None] * 6, None, 4, _fake_work(), _collect({}))
    assert len(pids) == 2 and _ended(pids)
    team.run_together(2, [None], None, 4, _fake_work(), _collect({}))
    for pid in pids:
        with pytest.raises(ChildProcessError):
            os.waitpid(pid, os.WNOHANG)


def test_a_batch_stopped_by_its_callback_kills_its_busy_children_at_once():
    work = _slow_in_the_children(60.0)

    def deliver(i, warm, result):
        busy.extend(set(_children()) - before)
        raise RuntimeError("stop here")

    busy: list[int] = []
    before = set(_children())  # a child of an earlier test may still be exiting
    t0 = time.monotonic()
    with pytest.raises(RuntimeError, match="stop here"):
        team.run_together(2, [None] * 4, None, 4, work, deliver)
    assert len(busy) == 1 and _ended(busy, timeout=10.0) and time.monotonic() - t0 < 10.0


def test_ctrl_c_is_the_caller_s_a_child_goes_on():
    work = _slow_in_the_children(0.3)

    got = {}
    before = set(_children())

    signalled = []

    def deliver(i, warm, result):
        if not got:
            for pid in set(_children()) - before:
                os.kill(pid, signal.SIGINT)
                signalled.append(pid)
        got[i] = result

    team.run_together(2, [None] * 4, None, 4, work, deliver)
    assert len(signalled) == 1  # the child was there, and was sent Ctrl-C
    assert sorted(got) == [0, 1, 2, 3] and all(r[0].tf == i for i, r in got.items())


def test_ctrl_c_in_the_caller_s_own_plan_still_delivers_what_the_children_finished():
    caller = os.getpid()

    def work(i, seed):
        if os.getpid() == caller:
            time.sleep(1.0)  # the child answers meanwhile
            raise KeyboardInterrupt
        time.sleep(0.3)  # so that the caller takes the other item
        return _fake_work()(i, seed)

    got = {}
    with pytest.raises(KeyboardInterrupt):
        team.run_together(2, [None, None], None, 4, work, _collect(got))
    assert len(got) == 1 and next(iter(got.values()))[1][0].tf in (0.0, 1.0)


def test_the_children_of_a_caller_that_died_exit():
    code = textwrap.dedent("""
        import os, sys, time
        from flexspace_rs import _forked_team as team
        caller = os.getpid()
        def work(i, seed):
            if os.getpid() != caller:
                time.sleep(0.2)
            return None, None, 0.0, 0.0
        def deliver(i, warm, result):
            kids = [d for d in os.listdir("/proc") if d.isdigit() and open(f"/proc/{d}/stat").read().rsplit(")", 1)[1].split()[1] == str(caller)]
            print(" ".join(kids), flush=True)
            os._exit(0)
        team.run_together(3, [None] * 20, None, 4, work, deliver)
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    pids = [int(p) for p in out.stdout.split()]
    assert out.returncode == 0 and len(pids) == 2, out.stderr
    assert _ended(pids, timeout=15.0)


def test_a_caller_that_exits_waits_for_its_children_so_that_none_outlives_it():
    code = textwrap.dedent("""
        import os, time
        from flexspace_rs import _forked_team as team
        real_exit = os._exit
        def slow_exit(code):  # only a child calls it: each takes a second to go
            time.sleep(1.0)
            real_exit(code)
        os._exit = slow_exit
        pids = team.run_together(3, [None] * 6, None, 4, lambda i, seed: (None, None, 0.0, 0.0), lambda *a: None)
        print(" ".join(map(str, pids)), flush=True)
    """)
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    pids = [int(p) for p in proc.stdout.readline().split()]  # not to EOF: the children hold the pipe too
    assert proc.wait(timeout=60) == 0 and len(pids) == 2
    assert not any(_running(p) for p in pids)  # gone when the caller was
    proc.stdout.close()


def test_plan_many_forks_only_from_a_single_threaded_caller(monkeypatch):
    calls = []
    monkeypatch.setattr(studies, "run_together", lambda *a: calls.append(a))
    s = fs.Scenario.paper().replace(eps_v=(0.042, 0.015, 0.01))  # refused at once
    monkeypatch.setattr(threading, "active_count", lambda: 2)  # a fork would copy one thread of two
    out = fs.plan_many([s, s], workers=2, progress=False)
    assert not calls and [o.error.type for o in out] == ["InfeasibleError"] * 2  # a pool's processes planned
    monkeypatch.setattr(threading, "active_count", lambda: 1)
    fs.plan_many([s, s], workers=2, progress=False)
    assert len(calls) == 1 and calls[0][0] == 2
