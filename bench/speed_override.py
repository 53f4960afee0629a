"""A live speed override's effect on the ETA, for the record: a job at 100 %, then 50 %.

A real daemon (its simulated arm inside) draws the bundled logo small and fast (25 mm wide at
150 mm/s); once a tenth of the plan has streamed, ``tracecell speed ID 50`` (the real command)
halves its speed. From the job's status publications: the ETA and progress of the last report
at 100 % and of the first at 50 %, the plan's remaining time they imply (ETA x speed) and
the whole stream's duration against the plan's. Wall times on a loaded machine vary; the ETA's
ratio does not (it is computed from the plan: ``eta_s / (1 - fraction)`` is the plan's duration
over the speed).

Run from the repository root:
    python -m bench.speed_override [--json out.json]
"""

from __future__ import annotations

import argparse
import base64
import logging
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))  # the tests' helpers import each other by module name

from support_daemon import Daemon

from bench.report import report

JOB_ID = "eta-1"
SLOW_AT = 0.1
"""Plan fraction at which ``tracecell speed`` is started (it takes a second or more to start and
ask: the override lands later, whenever its reply says)."""


def logo_job() -> dict[str, Any]:
    """The bundled logo, 25 mm wide at 150 mm/s."""
    data = base64.b64encode((ROOT / "config" / "samples" / "logo.png").read_bytes()).decode()
    return {"id": JOB_ID, "picture": {"format": "png", "data_base64": data}, "placement": {"width_mm": 25.0},
            "drawing_speed_mm_s": 150.0}


def run(folder: Path) -> dict[str, Any]:
    """One job slowed to 50 % at :data:`SLOW_AT`; the figures."""
    daemon = Daemon(folder).start()
    try:
        seen: dict[str, Any] = {}

        def on_status(doc: dict[str, Any]) -> None:
            p = doc.get("progress")
            if not p or doc.get("state") != "running" or "after" in seen:
                return
            if p["speed"] == 1.0:
                seen["before"] = p  # the last report at full speed
                if "cli" not in seen and p["fraction"] >= SLOW_AT:  # not waited for: it takes a while to start
                    seen["cli"] = subprocess.Popen(
                        [sys.executable, "-m", "cell.cli", "speed", JOB_ID, "50", "--config", str(daemon.config)],
                        cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
            elif p["speed"] == 0.5:
                seen["after"] = p  # the first report at half speed

        with daemon.client() as client:
            assert client.submit(logo_job())["state"] == "queued"
            final = client.follow(JOB_ID, on_status, timeout_s=300)
            info = client.info(JOB_ID)
            period_s = client.plan(JOB_ID)["plan"]["period_s"]
    finally:
        daemon.stop()
    before, after, cli = seen["before"], seen["after"], seen["cli"]
    cli_out, _ = cli.communicate(timeout=60)
    plan_s = before["setpoints"] * period_s
    execution = info["execution"]
    return {
        "final_state": final["state"],
        "speed_command": f"tracecell speed {JOB_ID} 50 -> exit {cli.returncode}: {cli_out.strip()}",
        "plan_duration_s": round(plan_s, 3),
        "before_fraction": round(before["fraction"], 4),
        "before_speed_pct": 100 * before["speed"],
        "before_eta_s": round(before["eta_s"], 3),
        "after_fraction": round(after["fraction"], 4),
        "after_speed_pct": 100 * after["speed"],
        "after_eta_s": round(after["eta_s"], 3),
        "after_plan_remaining_s": round(after["eta_s"] * after["speed"], 3),
        "eta_per_remaining_fraction_ratio": round((after["eta_s"] / (1 - after["fraction"]))
                                                  / (before["eta_s"] / (1 - before["fraction"])), 6),
        "stream_s": round(execution["finished_at"] - execution["started_at"], 3),
        "stream_s_at_100pct_would_be": round(plan_s, 3),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", default=str(ROOT / "bench" / "results" / "speed_override.json"))
    args = parser.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    with tempfile.TemporaryDirectory(prefix="tracecell-bench-speed-") as tmp:
        report(run(Path(tmp)), Path(args.json))


if __name__ == "__main__":
    main()
