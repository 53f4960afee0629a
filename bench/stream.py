"""Streaming timing bench: the JAKA driver sends 125 Hz setpoints to the simulated arm.

The simulated arm runs in its own process (``tracecell fake-robot``) and another process keeps a
core busy with a CPU-bound numpy loop (standing for planning), so the driver's send timing is
measured as it would be on the cell PC. Reports send-interval p50 / p99 / max and late cycles
(> 4 ms past the deadline) as a table and as JSON.

Run from the repository root:
    python -m bench.stream [--seconds 60 | --quick] [--variant NAME] [--rt-priority 50] [--baseline] [--json out.json]
    python -m bench.stream --compare legacy,default --repeat 3 [--seconds 60]
``--baseline`` first runs a bare absolute-deadline sleep loop for as long under the same load: the
scheduling floor of the machine, to tell the driver's lateness from the platform's.
``--variant`` picks the driver's timing settings: ``default`` is JakaConfig's, ``legacy`` has every
timing aid off, and ``AIDS`` joined by ``+`` add those aids to ``legacy`` (e.g. ``fifo+gc``).
``--compare`` runs the listed variants one after the other, each in a fresh process, ``--repeat``
rounds interleaved (so a change of machine load hits all of them), and prints one line per run.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import re
import resource
import signal
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from cell.robot import load_cell_robot
from drivers.clock import PeriodicClock
from drivers.jaka import JakaConfig, JakaDriver
from drivers.realtime import set_thread_realtime

log = logging.getLogger("bench.stream")
ROOT = Path(__file__).resolve().parent.parent
PERIOD_S = 0.008
TARGET_P99_S = 0.009
LATE_LIMIT_S = 0.004

#: Timing settings of the driver with every aid off.
_LEGACY: dict[str, object] = {"realtime_priority": None, "freeze_gc": False}
#: The timing aids a ``--variant`` can add to ``legacy`` (JakaConfig overrides).
AIDS: dict[str, dict[str, object]] = {
    "fifo": {"realtime_priority": 50},
    "gc": {"freeze_gc": True},
}


def variant_timing(variant: str) -> dict[str, object]:
    """JakaConfig timing overrides of a variant: ``default`` (none), ``legacy`` or aids joined by ``+``."""
    if variant == "default":
        return {}
    timing = dict(_LEGACY)
    for aid in variant.split("+"):
        if aid != "legacy" and aid not in AIDS:
            raise argparse.ArgumentTypeError(f"unknown variant part {aid!r}: use default, legacy or {'+'.join(AIDS)}")
        timing.update(AIDS.get(aid, {}))
    return timing


def _variant(text: str) -> str:
    """argparse type of ``--variant``: the name, validated."""
    variant_timing(text)
    return text


def _variants(text: str) -> list[str]:
    """argparse type of ``--compare``: comma-separated variant names, validated."""
    return [_variant(v) for v in text.split(",")]


def cpu_load() -> None:
    """Busy loop standing for planning: dense linear algebra on one thread, forever."""
    rng = np.random.default_rng(0)
    a = rng.standard_normal((200, 200))
    b = rng.standard_normal(200)
    while True:
        np.linalg.solve(a, b)


def sleep_loop_baseline(seconds: float, priority: int | None) -> dict[str, float]:
    """The platform's floor: a bare absolute-deadline sleep loop (no sockets), lateness in ms."""
    lateness = np.empty(int(round(seconds / PERIOD_S)))

    def loop() -> None:
        set_thread_realtime(priority)
        clock = PeriodicClock(PERIOD_S)
        for i in range(len(lateness)):
            deadline = clock.wait()
            lateness[i] = time.monotonic() - deadline

    thread = threading.Thread(target=loop, name="baseline")
    thread.start()
    thread.join()
    ms = lateness * 1e3
    return {
        "lateness_p99_ms": float(np.percentile(ms, 99)),
        "lateness_max_ms": float(ms.max()),
        "late_cycles_over_4ms": int(np.count_nonzero(ms > LATE_LIMIT_S * 1e3)),
    }


def start_fake_robot(
    model: str, log_path: Path, priority: int | None, extra: tuple[str, ...] = ()
) -> tuple[subprocess.Popen[bytes], int, int]:
    """Start ``tracecell fake-robot`` on free ports (log to ``log_path``, ``extra`` arguments);
    return it and its ports.

    ``priority``: SCHED_FIFO priority for it (set before it starts its threads, which inherit
    it), as it stands for a controller that has a machine of its own.
    """
    with log_path.open("wb") as log_file:
        proc = subprocess.Popen(
            [sys.executable, "-m", "cell.cli", "fake-robot", "--port", "0", "--status-port", "0",
             "--model", model, "--power-on-delay", "0.1", *extra],
            cwd=ROOT, stderr=log_file,
        )
    if priority is not None:
        try:
            os.sched_setscheduler(proc.pid, os.SCHED_FIFO, os.sched_param(priority))
        except OSError as exc:
            log.warning("cannot give the simulated arm real-time priority: %s", exc)
    deadline = time.monotonic() + 15.0
    while time.monotonic() < deadline and proc.poll() is None:
        if (m := re.search(r"command port (\d+), status port (\d+)", log_path.read_text())) is not None:
            return proc, int(m.group(1)), int(m.group(2))
        time.sleep(0.05)
    proc.kill()
    proc.wait()
    raise RuntimeError(f"fake-robot did not start; see {log_path}")


def motion(start: np.ndarray, seconds: float) -> np.ndarray:
    """Smooth joint motion from rest inside the limits: (1 - cos) swings of up to 0.3 rad, 4 s period, rad."""
    t = np.arange(1, int(round(seconds / PERIOD_S)) + 1) * PERIOD_S
    scale = np.linspace(1.0, 0.5, start.shape[0])
    return start + 0.15 * (1.0 - np.cos(2 * np.pi * t / 4.0))[:, None] * scale


def main(argv: list[str] | None = None) -> int:
    """Command line entry; returns 0 if the stream completed."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=60.0, help="stream length, s (default 60)")
    parser.add_argument("--quick", action="store_true", help="5 s instead")
    parser.add_argument("--model", default="jaka-zu7")
    parser.add_argument("--json", type=Path, help="also write the figures to this file")
    parser.add_argument("--no-load", action="store_true", help="skip the CPU-load process")
    parser.add_argument(
        "--variant", type=_variant, default="default",
        help="driver timing: default (JakaConfig's), legacy (all aids off) or aids joined by + (e.g. fifo+gc)"
    )
    parser.add_argument(
        "--rt-priority", type=int,
        help="SCHED_FIFO priority of the driver's threads, overriding the variant's (the simulated arm gets 10 less)",
    )
    parser.add_argument(
        "--compare", type=_variants, help="comma-separated variants to run interleaved, each in its own process"
    )
    parser.add_argument("--repeat", type=int, default=1, help="rounds of --compare (default 1)")
    parser.add_argument(
        "--baseline", action="store_true",
        help="first measure a bare sleep loop for as long, under the same load (the platform's floor)",
    )
    parser.add_argument("--cpu-load", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.cpu_load:
        cpu_load()
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    seconds = 5.0 if args.quick else args.seconds
    if args.compare:
        return compare(args.compare, args.repeat, seconds, args.no_load)
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    loader = None if args.no_load else subprocess.Popen(
        [sys.executable, "-m", "bench.stream", "--cpu-load"], cwd=ROOT, env=env
    )
    try:
        with tempfile.TemporaryDirectory() as tmp:
            return _run(args, seconds, loader is not None, Path(tmp) / "fake-robot.log")
    finally:
        if loader is not None:
            loader.terminate()
            loader.wait()


def compare(variants: list[str], repeat: int, seconds: float, no_load: bool) -> int:
    """Run each variant ``repeat`` times, interleaved, each in a fresh bench process; print a table.

    Returns 0 if every stream completed.
    """
    print(
        f"{'round':>5} {'variant':<14} {'p50 ms':>7} {'p99 ms':>7} {'max ms':>7} {'late max ms':>11} "
        f"{'late>4ms':>8} {'cpu %':>6} {'majflt':>6} {'loadavg':>11}",
        flush=True,
    )
    status = 0
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "figures.json"
        for round_ in range(1, repeat + 1):
            for variant in variants:
                cmd = [sys.executable, "-m", "bench.stream", "--variant", variant, "--seconds", str(seconds),
                       "--json", str(out), *(["--no-load"] if no_load else [])]
                out.unlink(missing_ok=True)
                status |= subprocess.run(cmd, cwd=ROOT, stdout=subprocess.DEVNULL).returncode
                if not out.exists():
                    print(f"{round_:>5} {variant:<14} bench process failed", flush=True)
                    status = 1
                    continue
                f = json.loads(out.read_text())
                print(
                    f"{round_:>5} {variant:<14} {f['interval_p50_ms']:>7.3f} {f['interval_p99_ms']:>7.3f} "
                    f"{f['interval_max_ms']:>7.3f} {f['lateness_max_ms']:>11.3f} {f['late_cycles_over_4ms']:>8} "
                    f"{f['process_cpu_percent']:>6.1f} {f['major_page_faults']:>6} {f['loadavg_1min_before']:>5.2f}-{f['loadavg_1min_after']:<5.2f}",
                    flush=True,
                )
    return status


def _run(args: argparse.Namespace, seconds: float, loaded: bool, log_path: Path) -> int:
    """Start the simulated arm, stream, print the figures; returns the exit code."""
    load_before = os.getloadavg()
    timing = variant_timing(args.variant)
    if args.rt_priority is not None:
        timing["realtime_priority"] = args.rt_priority
    config = JakaConfig(**timing)  # type: ignore[arg-type]
    priority = config.realtime_priority
    baseline = sleep_loop_baseline(seconds, priority) if args.baseline else None
    sim_priority = None if priority is None else max(1, priority - 10)
    robot, command_port, status_port = start_fake_robot(args.model, log_path, sim_priority)
    try:
        limits = load_cell_robot(args.model)[1]
        config = replace(config, command_port=command_port, status_port=status_port)
        with JakaDriver(limits, config) as driver:
            driver.prepare()
            setpoints = motion(driver.state.joints_rad, seconds)
            started = time.monotonic()
            cpu_started = time.process_time()
            faults_started = resource.getrusage(resource.RUSAGE_SELF).ru_majflt
            result = driver.stream(setpoints)
            elapsed = time.monotonic() - started
            cpu_s = time.process_time() - cpu_started
            major_faults = resource.getrusage(resource.RUSAGE_SELF).ru_majflt - faults_started
    finally:
        robot.send_signal(signal.SIGTERM)
        robot.wait(timeout=10)
    s = result.stats
    figures = {
        "seconds": seconds,
        "elapsed_s": elapsed,
        "reason": result.reason.value,
        "setpoints": int(len(setpoints)),
        "accepted": result.last_accepted_index + 1,
        "interval_p50_ms": s.interval_p50_s * 1e3,
        "interval_p99_ms": s.interval_p99_s * 1e3,
        "interval_max_ms": s.interval_max_s * 1e3,
        "lateness_max_ms": s.lateness_max_s * 1e3,
        "late_cycles_over_4ms": s.late_cycles,
        "process_cpu_percent": 100.0 * cpu_s / elapsed,
        "major_page_faults": major_faults,
        "cpu_load_process": loaded,
        "variant": args.variant,
        "timing": {k: getattr(config, k) for k in _LEGACY},
        "cores": os.cpu_count(),
        "loadavg_1min_before": load_before[0],
        "loadavg_1min_after": os.getloadavg()[0],
        "target_met": s.interval_p99_s <= TARGET_P99_S and s.lateness_max_s <= LATE_LIMIT_S,
        "baseline_sleep_loop": baseline,
    }
    rows = [
        ("stream", f"{seconds:.0f} s, {len(setpoints)} setpoints at 125 Hz -> {result.reason.value}"),
        ("accepted", f"{figures['accepted']}"),
        ("interval p50", f"{figures['interval_p50_ms']:.3f} ms"),
        ("interval p99", f"{figures['interval_p99_ms']:.3f} ms (target <= 9.000)"),
        ("interval max", f"{figures['interval_max_ms']:.3f} ms"),
        ("max lateness", f"{figures['lateness_max_ms']:.3f} ms (target <= 4.000)"),
        ("late cycles > 4 ms", f"{s.late_cycles}"),
        ("scheduling", "normal" if priority is None
         else f"SCHED_FIFO {priority} (driver), {sim_priority} (simulated arm)"),
        ("timing", f"variant {args.variant}: gc {'frozen' if config.freeze_gc else 'on'} while streaming"),
        ("driver process CPU", f"{figures['process_cpu_percent']:.1f} % of a core while streaming, "
                               f"{major_faults} major page faults"),
        ("load", f"cpu-load process {'on' if loaded else 'off'}, {os.cpu_count()} cores, "
                 f"loadavg {load_before[0]:.2f} -> {figures['loadavg_1min_after']:.2f}"),
    ]
    if baseline is not None:
        rows.append((
            "baseline sleep loop",
            f"lateness p99 {baseline['lateness_p99_ms']:.3f} ms, max {baseline['lateness_max_ms']:.3f} ms, "
            f"{baseline['late_cycles_over_4ms']} > 4 ms",
        ))
    width = max(len(k) for k, _ in rows)
    print("\n".join(f"{k:<{width}}  {v}" for k, v in rows))
    print(json.dumps(figures))
    if args.json is not None:
        args.json.write_text(json.dumps(figures, indent=2) + "\n")
    return 0 if result.ok else 1


if __name__ == "__main__":
    sys.exit(main())
