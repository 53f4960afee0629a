"""Isolation bench: nothing a client does may delay a setpoint.

The real daemon (driver ``jaka``) streams the sample logo at 80 mm (jaka-zu7, ~5 700 setpoints,
~46 s) to ``tracecell fake-robot`` (the simulated arm in its own process, SCHED_FIFO 40 where
allowed, as a controller with a machine of its own) while clients, each with its own Zenoh
session, load the daemon:

- a poller asks ``jobs/<id>/info`` of the streaming job at 10 Hz;
- one more asks ``jobs/<id>/plan`` (the whole plan, ~0.4 MB: as large as the old ``info``) at
  10 Hz, in every tree that has that key (not the base commit a942963);
- a flood: 12 submissions of a ~3.5 MB picture (random noise PNG, base64 ~4.7 MB: parsed,
  validated, stored, then refused by the planner) one after the other, and 600 small dry-run
  jobs enqueued in bursts of 50;
- a dashboard-like subscriber follows ``robot/joints`` and every job's status.

Send timing is measured twice, and the two say different things:

- the *send log* is the stream process's own: ``time.monotonic()`` taken by the send thread right
  after each ``send()`` returned, against that setpoint's deadline (the job's ``execution``). A
  late cycle there is the sender's: its thread did not run, or did not hold the interpreter lock,
  in time;
- *at the arm* is the time the fake robot's reader thread got the bytes back from ``recv()``
  (``--record``; a Python process of its own under SCHED_FIFO 40), against the 8 ms grid that fits
  the arrivals best (the earliest arrival sets the grid). It adds the loopback's delivery and the
  fake robot's own scheduling: a cycle late here but not in the send log is the measuring side's.

A late cycle is a setpoint more than 4 ms late. Next to them, the machine's own pauses, twice:

- the *floor*: ``bench.pauses`` spinning right before each variant for ``--floor-seconds``
  (pauses of at least 4 ms, scaled to the stream's length): the machine before the load;
- the *probe beside*: ``bench.pauses --sleep 0.008`` in a process of its own for the whole stream,
  a thread sleeping to 8 ms deadlines at the send thread's SCHED_FIFO priority, so under the
  same load as the stream: its wake-ups more than 4 ms late, the steal time meanwhile, and how
  many of the stream's late cycles at the arm fall on one of its late wake-ups (within 16 ms);
  those are the machine's pauses, met by any thread, not something the stream process did.

The send log also says why each of its late cycles was late (the job's ``execution.late_causes``:
waiting for a CPU, on a CPU, waiting for the interpreter lock, or asleep and woken late). And
what the processes got: the stream process's scheduling as it logs it at start, and the policies
of the fake robot's threads.

"before" is another commit (default: the base commit, in-process streaming thread), checked out
in a temporary ``git worktree`` and run by the same bench (same fake robot, same load); "after" is
this tree.

Run from the repository root:
    python -m bench.isolation [--quick] [--before a942963 | --no-before] [--json PATH]
``--quick`` measures each floor for 10 s instead of 30 s (the streams keep their length).
"""

from __future__ import annotations

import argparse
import base64
import json
import logging
import math
import os
import re
import signal
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))  # the tests' helpers import each other by module name

from bench.stream import start_fake_robot
from cell.client import CellClient, CellClientError
from drivers.jaka import JakaConfig
from drivers.realtime import thread_policies
from support_daemon import KEYS, Daemon

log = logging.getLogger("bench.isolation")
BASE_COMMIT = "a942963"
MODEL = "jaka-zu7"
WIDTH_MM = 80.0
PERIOD_S = 0.008
LATE_S = 0.004
POLL_HZ = 10.0
BIG_PICTURES = 12
SMALL_JOBS = 600
SMALL_BURST = 50
SMALL_BURST_EVERY_S = 2.0
JOB_ID = "isolation-logo"
TARGET_P99_S = PERIOD_S + 0.001


@dataclass(frozen=True)
class Ports:
    """The fake robot's ports."""

    command_port: int
    status_port: int


def noise_picture(seed: int, side_px: int = 1100) -> str:
    """A PNG of random noise (~3.5 MB: incompressible), base64."""
    pixels = np.random.default_rng(seed).integers(0, 256, (side_px, side_px, 3), dtype=np.uint8)
    ok, data = cv2.imencode(".png", pixels)
    assert ok
    return base64.b64encode(data.tobytes()).decode()


def logo_job() -> dict[str, Any]:
    """The streamed job: the sample logo, 80 mm wide."""
    data = base64.b64encode((ROOT / "config" / "samples" / "logo.png").read_bytes()).decode()
    return {"id": JOB_ID, "picture": {"format": "png", "data_base64": data}, "placement": {"width_mm": WIDTH_MM}}


class Load:
    """The clients loading the daemon while the job streams; each thread has its own session.

    :param daemon: the daemon under load.
    :param poll_plan: also poll ``jobs/<id>/plan``.
    """

    def __init__(self, daemon: Daemon, poll_plan: bool) -> None:
        self._daemon = daemon
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self.figures: dict[str, Any] = {"info": [], "plan": [], "big_submissions": [], "small_enqueued": 0,
                                        "joints_received": 0, "statuses_received": 0, "errors": []}
        pictures = [noise_picture(i) for i in range(BIG_PICTURES)]
        self.big_picture_mb = len(pictures[0]) * 3 / 4 / 1e6
        targets = [(self._poll, ("info",)), (self._submit_big, (pictures,)), (self._enqueue_small, ()),
                   (self._follow, ())]
        if poll_plan:
            targets.append((self._poll, ("plan",)))
        self._threads = [threading.Thread(target=self._guarded, args=(fn, args), daemon=True) for fn, args in targets]

    def start(self) -> None:
        for thread in self._threads:
            thread.start()

    def stop(self) -> dict[str, Any]:
        """Stop every client; the figures of the load."""
        self._stop.set()
        for thread in self._threads:
            thread.join(60)
        f = self.figures
        out: dict[str, Any] = {}
        for kind in ("info", "plan"):
            if f[kind]:
                latency = np.array([lat for lat, _ in f[kind]]) * 1e3
                out[f"{kind}_replies"] = len(f[kind])
                out[f"{kind}_latency_p50_ms"] = float(np.percentile(latency, 50))
                out[f"{kind}_latency_max_ms"] = float(latency.max())
                out[f"{kind}_reply_kb"] = float(np.mean([size for _, size in f[kind]]) / 1e3)
        out["big_submissions"] = len(f["big_submissions"])
        out["big_picture_mb"] = self.big_picture_mb
        out["big_submit_latency_max_s"] = max(f["big_submissions"], default=float("nan"))
        out["small_enqueued"] = f["small_enqueued"]
        out["joints_received"] = f["joints_received"]
        out["statuses_received"] = f["statuses_received"]
        out["client_errors"] = f["errors"][:5]
        return out

    def _guarded(self, fn: Any, args: tuple[Any, ...]) -> None:
        try:
            with self._daemon.client(timeout_s=60) as client:
                fn(client, *args)
        except Exception as exc:  # a client failure is a figure, not a crash of the bench
            with self._lock:
                self.figures["errors"].append(f"{fn.__name__}: {type(exc).__name__}: {exc}")

    def _poll(self, client: CellClient, kind: str) -> None:
        key = KEYS.job_info(JOB_ID) if kind == "info" else KEYS.job_plan(JOB_ID)
        period = 1.0 / POLL_HZ
        next_at = time.monotonic()
        while not self._stop.is_set():
            started = time.monotonic()
            doc = client.query(key)
            latency = time.monotonic() - started
            with self._lock:
                self.figures[kind].append((latency, len(json.dumps(doc))))
            next_at = max(next_at + period, time.monotonic())
            self._stop.wait(next_at - time.monotonic())

    def _submit_big(self, client: CellClient, pictures: list[str]) -> None:
        for i, data in enumerate(pictures):
            if self._stop.is_set():
                return
            started = time.monotonic()
            client.submit({"id": f"big-{i}", "picture": {"format": "png", "data_base64": data}, "dry_run": True})
            with self._lock:
                self.figures["big_submissions"].append(time.monotonic() - started)

    def _enqueue_small(self, client: CellClient) -> None:
        n = 0
        while n < SMALL_JOBS and not self._stop.is_set():
            for _ in range(SMALL_BURST):
                x = float(n % 20)
                client.enqueue({"id": f"small-{n}", "picture": {"contours": [[[x, 0.0], [x + 5, 0.0], [x + 5, 5.0]]]},
                                "dry_run": True})
                n += 1
            with self._lock:
                self.figures["small_enqueued"] = n
            self._stop.wait(SMALL_BURST_EVERY_S)

    def _follow(self, client: CellClient) -> None:
        def on_joints(_key: str, _doc: dict[str, Any]) -> None:
            with self._lock:
                self.figures["joints_received"] += 1

        def on_status(_key: str, _doc: dict[str, Any]) -> None:
            with self._lock:
                self.figures["statuses_received"] += 1

        client.subscribe(KEYS.joints, on_joints)
        client.subscribe(KEYS.job_status("*"), on_status)
        self._stop.wait()


def arm_timing(times_s: np.ndarray) -> dict[str, Any]:
    """Send timing as the arm saw it: arrival intervals, lateness on the best 8 ms grid (ms)."""
    intervals = np.diff(times_s) * 1e3
    offsets = times_s - np.arange(len(times_s)) * PERIOD_S
    lateness = (offsets - offsets.min()) * 1e3
    return {
        "late_cycles": int(np.count_nonzero(lateness > LATE_S * 1e3)),
        "interval_p50_ms": float(np.percentile(intervals, 50)),
        "interval_p99_ms": float(np.percentile(intervals, 99)),
        "interval_max_ms": float(intervals.max()),
        "lateness_max_ms": float(lateness.max()),
    }


def own_timing(execution: dict[str, Any]) -> dict[str, Any]:
    """Send timing from the stream's own send log (the job's execution summary), ms."""
    def ms(key: str) -> float:
        value = execution.get(key)
        return float("nan") if value is None else value * 1e3

    return {
        "late_cycles": execution.get("late_cycles"),
        "late_causes": execution.get("late_causes"),
        "interval_p50_ms": ms("interval_p50_s"),
        "interval_p99_ms": ms("interval_p99_s"),
        "interval_max_ms": ms("interval_max_s"),
        "lateness_max_ms": ms("lateness_max_s"),
    }


def start_probe_beside(out: Path) -> subprocess.Popen[str]:
    """``bench.pauses --sleep`` at the send thread's priority, until :func:`stop_probe_beside`."""
    probe = subprocess.Popen(
        [sys.executable, "-m", "bench.pauses", "--sleep", str(PERIOD_S), "--seconds", "3600", "--cpu", "-1",
         "--priority", str(JakaConfig().realtime_priority or 0), "--json", str(out)],
        cwd=ROOT, stdout=subprocess.PIPE, text=True,
    )
    assert probe.stdout is not None and probe.stdout.readline().strip() == "probing", "the probe did not start"
    return probe


def stop_probe_beside(probe: subprocess.Popen[str], out: Path) -> dict[str, Any]:
    """Stop the probe (SIGTERM: it writes its figures); its figures."""
    probe.send_signal(signal.SIGTERM)
    try:
        probe.wait(30)
    except subprocess.TimeoutExpired:
        probe.kill()
        probe.wait()
        raise
    return json.loads(out.read_text())


def arm_late_times(times_s: np.ndarray) -> np.ndarray:
    """Arrival times (monotonic s) of the setpoints more than 4 ms late at the arm (see :func:`arm_timing`)."""
    offsets = times_s - np.arange(len(times_s)) * PERIOD_S
    return times_s[(offsets - offsets.min()) > LATE_S]


def beside_figures(probe: dict[str, Any], late_arrivals_s: np.ndarray) -> dict[str, Any]:
    """The probe's late wake-ups and how many late arrivals at the arm fall on one of them
    (an arrival within 16 ms of a wake-up at least 1 ms late: during it, or the cycle after)."""
    wakes = [(w["at_s"], w["late_ms"] / 1e3) for w in probe["late_wakes"] if w["late_ms"] >= 1.0]
    shared = sum(any(at - 2 * PERIOD_S <= t <= at + late + 2 * PERIOD_S for at, late in wakes) for t in late_arrivals_s)
    return {
        "seconds": probe["seconds_slept"],
        "late_wakes_4ms": probe["late_at_least_ms"]["4.0"],
        "max_late_ms": probe["max_late_ms"],
        "steal_s": probe["steal_s"],
        "arm_late_cycles_on_a_probe_pause": int(shared),
        "arm_late_cycles": int(len(late_arrivals_s)),
    }


def stream_scheduling(daemon_log: Path) -> str:
    """What the stream process logged it got at start (the last start in ``daemon_log``)."""
    lines = [line for line in daemon_log.read_text(errors="replace").splitlines() if re.search(r"stream process \d+ up", line)]
    return lines[-1].split(" up ", 1)[1] if lines else "not logged (tree without that log line)"


def run_variant(name: str, root: Path, tmp: Path, floor_s: float) -> dict[str, Any]:
    """The pause floor, then the logo streamed under load by the daemon of ``root``; the figures."""
    poll_plan = "def job_plan" in (root / "cell" / "keys.py").read_text()
    folder = tmp / name
    folder.mkdir()
    floor = pause_floor(floor_s, folder)
    record = folder / "arm.npz"
    robot, command_port, status_port = start_fake_robot(MODEL, folder / "arm.log", 40, ("--record", str(record)))
    load_before = os.getloadavg()[0]
    try:
        daemon = Daemon(folder, Ports(command_port, status_port), robot=MODEL, root=root, claim_settle_s=None).start(timeout_s=60)
        try:
            with daemon.client(timeout_s=60) as client:
                reply = client.submit(logo_job())
                assert reply.get("state") == "queued", reply
                load = Load(daemon, poll_plan)
                probe = start_probe_beside(folder / "beside.json")
                try:
                    load.start()
                    final = client.follow(JOB_ID, timeout_s=600)
                    load_figures = load.stop()
                finally:
                    beside = stop_probe_beside(probe, folder / "beside.json")
                arm_threads = thread_policies(robot.pid)
                info = client.info(JOB_ID)
                plan = info["plan"] if "trajectory" in (info.get("plan") or {}) else client.plan(JOB_ID)["plan"]
        finally:
            daemon.stop(timeout_s=120)
    finally:
        robot.send_signal(signal.SIGTERM)
        robot.wait(60)
    execution = info.get("execution") or {}
    arrivals = np.load(record)["times_s"]
    sent = int(execution.get("sent") or 0)
    figures: dict[str, Any] = {
        "tree": str(root),
        "final_state": final.get("state"),
        "reason": execution.get("reason"),
        "sent": sent,
        "plan_samples": plan["trajectory"]["samples"],
        "contours": len(plan["contours"]),
        "every_contour_drawn": final.get("state") == "done" and sent == plan["trajectory"]["samples"],
        "stream_s": sent * PERIOD_S,
        "own": own_timing(execution),
        "arm": arm_timing(arrivals[-sent:]) if sent > 1 else {},
        "load": load_figures,
        "loadavg_1min_before": load_before,
        "loadavg_1min_after": os.getloadavg()[0],
        "floor": floor,
        "floor_late_cycles": floor["gaps_at_least_ms"]["4.0"] * sent * PERIOD_S / floor["seconds_spun"],
        "beside": beside_figures(beside, arm_late_times(arrivals[-sent:]) if sent > 1 else np.array([])),
        "stream_process": stream_scheduling(daemon.log),
        "fake_robot_threads": arm_threads,
    }
    return figures


def pause_floor(seconds: float, tmp: Path) -> dict[str, Any]:
    """``bench.pauses`` for ``seconds`` (its own process: it pins itself to a CPU)."""
    out = tmp / "pauses.json"
    subprocess.run([sys.executable, "-m", "bench.pauses", "--seconds", str(seconds), "--json", str(out)],
                   cwd=ROOT, check=True, stdout=subprocess.DEVNULL)
    return json.loads(out.read_text())


def checkout(rev: str, where: Path) -> Path:
    """``rev`` in a temporary git worktree at ``where``."""
    subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(where), rev],
                   check=True, capture_output=True)
    return where


def _causes(own: dict[str, Any]) -> str:
    c = own.get("late_causes")
    if not c:
        return "-"
    return f"{c['run_queue']} / {c['on_cpu']} / {c['lock']} / {c['wake']}; {c['run_queue_max_s'] * 1e3:.1f}"


def print_table(figures: dict[str, Any]) -> None:
    """The comparison as a table."""
    variants = [v for v in ("before", "after") if v in figures]
    rows: list[tuple[str, list[str]]] = []

    def row(label: str, fmt: Any) -> None:
        rows.append((label, [fmt(figures[v]) for v in variants]))

    row("job", lambda f: f"{f['final_state']} ({f['reason']}), {f['sent']}/{f['plan_samples']} setpoints, {f['contours']} contours")
    for where in ("own", "arm"):
        label = "send log" if where == "own" else "at the arm"
        row(f"{label}: late cycles > 4 ms", lambda f, w=where: f"{f[w].get('late_cycles')}")
        row(f"{label}: interval p50/p99/max ms",
            lambda f, w=where: f"{f[w].get('interval_p50_ms', float('nan')):.2f} / {f[w].get('interval_p99_ms', float('nan')):.2f} / {f[w].get('interval_max_ms', float('nan')):.1f}")
        row(f"{label}: max lateness ms", lambda f, w=where: f"{f[w].get('lateness_max_ms', float('nan')):.1f}")
        if where == "own":
            row("send log: why late: run queue / on CPU / lock / wake; longest CPU wait ms", lambda f: _causes(f["own"]))
    row("probe beside (sleeper, same priority): wakes > 4 ms late, latest ms, steal s",
        lambda f: f"{f['beside']['late_wakes_4ms']} in {f['beside']['seconds']:.0f} s, {f['beside']['max_late_ms']:.1f}, "
                  f"{f['beside']['steal_s'] if f['beside']['steal_s'] is None else round(f['beside']['steal_s'], 2)}")
    row("late cycles at the arm on a pause the probe saw too",
        lambda f: f"{f['beside']['arm_late_cycles_on_a_probe_pause']} of {f['beside']['arm_late_cycles']}")
    row("stream process got", lambda f: f["stream_process"])
    row("fake robot's threads", lambda f: ", ".join(f"{n} x {p}" for p, n in f["fake_robot_threads"].items()))
    row("floor: pauses >= 4 ms in a stream this long",
        lambda f: f"{f['floor_late_cycles']:.1f} ({f['floor']['gaps_at_least_ms']['4.0']} in "
                  f"{f['floor']['seconds_spun']:.0f} s, largest {f['floor']['max_gap_ms']:.1f} ms)")
    row("info polls (10 Hz): replies, p50/max ms, kB",
        lambda f: f"{f['load'].get('info_replies')}, {f['load'].get('info_latency_p50_ms', float('nan')):.0f}/"
                  f"{f['load'].get('info_latency_max_ms', float('nan')):.0f}, {f['load'].get('info_reply_kb', float('nan')):.1f}")
    row("plan polls (10 Hz): replies, p50/max ms, kB",
        lambda f: "-" if "plan_replies" not in f["load"] else
        f"{f['load']['plan_replies']}, {f['load']['plan_latency_p50_ms']:.0f}/{f['load']['plan_latency_max_ms']:.0f}, {f['load']['plan_reply_kb']:.0f}")
    row("big submissions (MB each), small enqueued",
        lambda f: f"{f['load']['big_submissions']} ({f['load']['big_picture_mb']:.1f}), {f['load']['small_enqueued']}")
    row("subscriber: joints / statuses received", lambda f: f"{f['load']['joints_received']} / {f['load']['statuses_received']}")
    row("client errors", lambda f: "; ".join(f["load"]["client_errors"]) or "none")
    row("loadavg (1 min) before -> after", lambda f: f"{f['loadavg_1min_before']:.2f} -> {f['loadavg_1min_after']:.2f}")
    names = {"before": f"before ({figures.get('before_rev', BASE_COMMIT)})", "after": "after (this tree)"}
    width = max(len(label) for label, _ in rows)
    cols = [max(len(names[v]), *(len(values[i]) for _, values in rows)) for i, v in enumerate(variants)]
    print(f"{'':<{width}}  " + "  ".join(f"{names[v]:<{c}}" for v, c in zip(variants, cols)))
    for label, values in rows:
        print(f"{label:<{width}}  " + "  ".join(f"{value:<{c}}" for value, c in zip(values, cols)))
    print(f"targets (after): p99 interval <= {TARGET_P99_S * 1e3:.1f} ms at the arm and in the send log, "
          f"late cycles <= the floor: {'met' if figures.get('targets_met') else 'NOT met'}; "
          f"with the probe beside (the same run's pauses under its load) as the floor: "
          f"{'met' if figures.get('targets_met_beside') else 'NOT met'}")


def main(argv: list[str] | None = None) -> int:
    """Command line entry; returns 0 if every stream drew the whole plan."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="a 10 s pause floor instead of 30 s")
    parser.add_argument("--floor-seconds", type=float, help="length of the pause-floor measurement, s")
    parser.add_argument("--before", default=BASE_COMMIT, help=f"the commit to compare with (default {BASE_COMMIT})")
    parser.add_argument("--no-before", action="store_true", help="measure this tree only")
    parser.add_argument("--json", type=Path, help="where to write the figures (default bench/results/isolation[-quick].json)")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    out = args.json or ROOT / "bench" / "results" / ("isolation-quick.json" if args.quick else "isolation.json")
    floor_s = args.floor_seconds or (10.0 if args.quick else 30.0)
    figures: dict[str, Any] = {"cores": os.cpu_count(), "before_rev": None if args.no_before else args.before}
    with tempfile.TemporaryDirectory(prefix="tracecell-isolation-") as tmp_name:
        tmp = Path(tmp_name)
        if not args.no_before:
            base = checkout(args.before, tmp / "base-tree")
            try:
                figures["before"] = run_variant("before", base, tmp, floor_s)
            finally:
                subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(base)], check=False)
        figures["after"] = run_variant("after", ROOT, tmp, floor_s)
    after = figures["after"]
    p99_met = bool(
        after["every_contour_drawn"]
        and after["arm"].get("interval_p99_ms", 1e9) <= TARGET_P99_S * 1e3
        and after["own"].get("interval_p99_ms", 1e9) <= TARGET_P99_S * 1e3
    )
    late = after["arm"].get("late_cycles", 1e9)
    figures["targets_met"] = p99_met and late <= math.ceil(after["floor_late_cycles"])
    figures["targets_met_beside"] = p99_met and late <= after["beside"]["late_wakes_4ms"]
    print_table(figures)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(figures, indent=2) + "\n")
    print(f"wrote {out}")
    drawn = all(figures[v]["every_contour_drawn"] for v in ("before", "after") if v in figures)
    return 0 if drawn else 1


if __name__ == "__main__":
    try:
        sys.exit(main())
    except CellClientError as exc:
        print(f"bench.isolation: {exc}", file=sys.stderr)
        sys.exit(1)
