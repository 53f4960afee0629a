"""``tracecell fake-robot`` as a separate process: serves the protocol, exits 0 on SIGTERM."""

from __future__ import annotations

import re
import signal
import subprocess
import sys

import numpy as np

from cell.robot import load_cell_robot
from drivers.jaka import JakaConfig, JakaDriver


def test_fake_robot_serves_a_driver_and_closes_on_sigterm() -> None:
    proc = subprocess.Popen(
        [sys.executable, "-m", "cell.cli", "fake-robot", "--port", "0", "--status-port", "0",
         "--power-on-delay", "0.05"],
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert proc.stderr is not None
        ports = None
        for line in proc.stderr:
            if (m := re.search(r"command port (\d+), status port (\d+)", line)) is not None:
                ports = int(m.group(1)), int(m.group(2))
                break
        assert ports is not None, "fake-robot did not report its ports"
        limits = load_cell_robot("jaka-zu7")[1]
        with JakaDriver(limits, JakaConfig(command_port=ports[0], status_port=ports[1])) as driver:
            driver.prepare()
            start = driver.state.joints_rad
            setpoints = start + np.linspace(0.0, 0.05, 30)[:, None]
            assert driver.stream(setpoints).ok
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 0
    assert "servo_move" in err and "fake-robot closed after 30 accepted setpoints" in err
