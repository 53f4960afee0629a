"""Platform pause probe: how long this machine stops a running thread on its own.

A thread spins reading the monotonic clock (under SCHED_FIFO when allowed, pinned to one CPU,
the cyclic GC off), for 900 ms of every second, and records every gap between two consecutive
readings longer than 0.5 ms, with the thread's involuntary context switches across the gap. A gap
with no context switch was not the guest's scheduler: the whole virtual CPU was stopped (steal
time, read from /proc/stat before and after). Such pauses delay any setpoint sent in them, and no
user-space code can remove them; they set the floor of ``bench/stream.py``'s late-cycle count.

``--sleep PERIOD`` probes the other way a stream meets the machine: a thread that sleeps to
absolute deadlines every PERIOD s (as the send thread does; unpinned unless ``--cpu``) and
records how late each wake-up was, with its own run-queue wait and wake-ups over the cycle
(:class:`drivers.realtime.ThreadClock`). A spinning thread keeps its virtual CPU busy; a sleeping
one lets it go idle, and a pause of the machine (the host stopping the VM's CPUs, e.g. a CPU
quota hit while the guest is saturated) delays its timer. Run beside a stream, under the same
load, it shows the pauses that stream meets that no code of the stream causes. It stops after
``--seconds`` or at SIGTERM, and writes its figures then.

Run from the repository root:
    python -m bench.pauses [--seconds 60] [--cpu 0] [--priority 90] [--sleep PERIOD] [--json out.json]
"""

from __future__ import annotations

import argparse
import gc
import json
import logging
import os
import resource
import signal
import time
from pathlib import Path
from typing import Any

from drivers.clock import PeriodicClock
from drivers.realtime import ThreadClock, set_thread_realtime

log = logging.getLogger("bench.pauses")
ROOT = Path(__file__).resolve().parent.parent
GAP_NS = 500_000
"""Gaps shorter than this (0.5 ms) are not recorded, ns."""
EDGES_MS = (0.5, 1.0, 2.0, 4.0, 8.0)


def steal_s() -> float | None:
    """Steal time summed over CPUs from /proc/stat (s), None where unavailable."""
    try:
        fields = Path("/proc/stat").read_text().splitlines()[0].split()
        return int(fields[8]) / os.sysconf("SC_CLK_TCK")
    except (OSError, IndexError, ValueError):
        return None


def involuntary_switches() -> int:
    """This thread's involuntary context switches so far."""
    return resource.getrusage(resource.RUSAGE_THREAD).ru_nivcsw


def spin(seconds: float) -> tuple[float, list[tuple[float, float, int]]]:
    """Spin on the clock for ``seconds`` (900 ms windows, 100 ms sleeps between them).

    Returns:
        seconds covered by spinning, and each gap over ``GAP_NS``: (time since start s, gap ms,
        involuntary context switches across it).
    """
    clock = time.perf_counter_ns
    start = prev = clock()
    end = start + int(seconds * 1e9)
    covered = 0
    gaps: list[tuple[float, float, int]] = []
    while prev < end:
        window_end = min(prev + 900_000_000, end)
        switches = involuntary_switches()
        while True:
            now = clock()
            gap = now - prev
            if gap > GAP_NS:
                after = involuntary_switches()
                gaps.append(((prev - start) / 1e9, gap / 1e6, after - switches))
                switches = after
            covered += gap
            prev = now
            if now >= window_end:
                break
        time.sleep(0.1)
        prev = clock()
    return covered / 1e9, gaps


def sleep_probe(seconds: float, period_s: float, stop: list[bool]) -> dict[str, Any]:
    """Sleep to absolute deadlines every ``period_s`` for ``seconds`` (or until ``stop[0]``);
    every wake-up later than ``GAP_NS``: monotonic time of the deadline s, lateness ms, the
    thread's run-queue wait over the cycle ms, its wake-ups over it."""
    clock, thread_clock = PeriodicClock(period_s), ThreadClock()
    started = time.monotonic()
    last = thread_clock.read()
    wakes = 0
    late: list[dict[str, float]] = []
    try:
        while not stop[0] and time.monotonic() - started < seconds:
            deadline = clock.wait()
            lateness = time.monotonic() - deadline
            now = thread_clock.read()
            wakes += 1
            if lateness * 1e9 > GAP_NS:
                row = {"at_s": deadline, "late_ms": lateness * 1e3}
                if now is not None and last is not None:
                    row.update(run_queue_ms=(now[1] - last[1]) * 1e3, wakeups=now[2] - last[2])
                late.append(row)
            last = now
    finally:
        thread_clock.close()
    return {"seconds_slept": time.monotonic() - started, "period_s": period_s, "wakes": wakes, "late_wakes": late}


def run(seconds: float, cpu: int | None, priority: int | None, sleep_s: float | None = None) -> dict[str, Any]:
    """The probe (see the module docstring); returns the figures."""
    if cpu is not None:
        os.sched_setaffinity(0, {cpu})
    realtime = set_thread_realtime(priority)
    steal_before = steal_s()
    gc.disable()
    if sleep_s is not None:
        stop = [False]
        signal.signal(signal.SIGTERM, lambda _sig, _frame: stop.__setitem__(0, True))
        print("probing", flush=True)  # (SIGTERM now stops it with its figures)
        try:
            probe = sleep_probe(seconds, sleep_s, stop)
        finally:
            gc.enable()
        steal_after = steal_s()
        lates = [w["late_ms"] for w in probe["late_wakes"]]
        return {
            "mode": "sleep",
            **{k: v for k, v in probe.items() if k != "late_wakes"},
            "cpu": cpu,
            "sched_fifo": realtime,
            "max_late_ms": max(lates, default=0.0),
            "late_at_least_ms": {str(e): sum(g >= e for g in lates) for e in EDGES_MS},
            "late_wakes": probe["late_wakes"],
            "steal_s": None if steal_before is None or steal_after is None else steal_after - steal_before,
        }
    try:
        covered, gaps = spin(seconds)
    finally:
        gc.enable()
    steal_after = steal_s()
    return {
        "mode": "spin",
        "seconds_spun": covered,
        "cpu": cpu,
        "sched_fifo": realtime,
        "max_gap_ms": max((g for _, g, _ in gaps), default=0.0),
        "gaps_at_least_ms": {str(e): sum(g >= e for _, g, _ in gaps) for e in EDGES_MS},
        "gaps_over_1ms_without_context_switch": sum(g >= 1.0 and cs == 0 for _, g, cs in gaps),
        "gaps_over_1ms": [{"t_s": t, "gap_ms": g, "involuntary_switches": cs} for t, g, cs in gaps if g >= 1.0],
        "steal_s": None if steal_before is None or steal_after is None else steal_after - steal_before,
    }


def print_table(f: dict[str, Any]) -> None:
    """The figures as a table."""
    if f["mode"] == "sleep":
        print(f"slept {f['seconds_slept']:.1f} s in {f['wakes']} periods of {f['period_s'] * 1e3:.1f} ms, "
              f"SCHED_FIFO {'on' if f['sched_fifo'] else 'off'}")
        print(f"latest wake-up       {f['max_late_ms']:.3f} ms (0: none later than {GAP_NS / 1e6} ms)")
        for edge, count in f["late_at_least_ms"].items():
            print(f"late >= {float(edge):4.1f} ms      {count}")
        print(f"steal time           {'n/a' if f['steal_s'] is None else format(f['steal_s'], '.2f') + ' s'}")
        return
    print(f"spun {f['seconds_spun']:.1f} s on cpu {f['cpu']}, SCHED_FIFO {'on' if f['sched_fifo'] else 'off'}")
    print(f"largest gap          {f['max_gap_ms']:.3f} ms")
    for edge, count in f["gaps_at_least_ms"].items():
        print(f"gaps >= {float(edge):4.1f} ms      {count}")
    over = len(f["gaps_over_1ms"])
    print(f"gaps >= 1 ms with no context switch in the guest: {f['gaps_over_1ms_without_context_switch']} of {over}")
    print(f"steal time           {'n/a' if f['steal_s'] is None else format(f['steal_s'], '.2f') + ' s'}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--cpu", type=int, default=0, help="CPU to pin the probe to (-1: no pinning)")
    ap.add_argument("--priority", type=int, default=90, help="SCHED_FIFO priority (0: normal scheduling)")
    ap.add_argument("--sleep", type=float, metavar="PERIOD", help="probe wake-ups of a periodic sleeper (period s) instead")
    ap.add_argument("--json", default=str(ROOT / "bench" / "results" / "pauses.json"))
    args = ap.parse_args()
    logging.basicConfig(level=logging.WARNING)
    figures = run(args.seconds, None if args.cpu < 0 else args.cpu, args.priority or None, args.sleep)
    print_table(figures)
    out = Path(args.json)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(figures, indent=2))


if __name__ == "__main__":
    main()
