"""The web dashboard in a real browser (headless system Chromium, Selenium): three real daemons,
each with its simulated arm, behind one Zenoh router; one ``tracecell dashboard`` process
connected to the router. The fleet page shows all three and follows a job on each; the cell page
shows a submitted job within 1 s of its ``queued`` status, progress advancing and the tool marker
moving; the operator cancels from the page and slows the running job down (the first cell's
simulated arm runs in the test process, recording); a killed daemon is shown lost within its
lease. Screenshots go to bench/results/dashboard/. No console errors on any page."""

from __future__ import annotations

import base64
import queue
import signal
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from support_browser import SCREENSHOTS, chrome, console_errors, system_browser  # noqa: F401 (fixture)
from support_daemon import ROOT, Daemon, job, make_arm
from support_dashboard import DashboardProcess, PlainRouter
from support_setpoints import assert_recorded_within_limits
from support_wait import until

from planning.kinematics import Kinematics, load_robot
from planning.workplane import WorkPlane

pytestmark = pytest.mark.usefixtures("system_browser")
CELLS = ("cell-a", "cell-b", "cell-c")
LEASE_S = 10.0  # Zenoh's default lease: the longest a lost daemon's token may outlive it
# a 30 mm square drawn at 10 mm/s: a stream of ~13 s, long enough to watch
SQUARE_30 = [[-15.0, -15.0], [15.0, -15.0], [15.0, 15.0], [-15.0, 15.0]]


def LOGO_JOB(job_id: str) -> dict[str, Any]:
    """The bundled logo, small and fast (25 mm wide at 150 mm/s: a stream of ~15 s)."""
    data = base64.b64encode((ROOT / "config" / "samples" / "logo.png").read_bytes()).decode()
    return {"id": job_id, "picture": {"format": "png", "data_base64": data}, "placement": {"width_mm": 25.0},
            "drawing_speed_mm_s": 150.0}


class Fleet:
    """The router, the daemons (by cell id; the first one's simulated arm :attr:`arm` in this
    process, the others' in their daemons), the dashboard, a browser."""

    def __init__(self, tmp: Path) -> None:
        self.router = PlainRouter(tmp)
        self.arm = make_arm()
        self.daemons: dict[str, Daemon] = {}
        self.dashboard: DashboardProcess | None = None
        self.driver: Any = None
        try:
            for cell in CELLS:
                folder = tmp / cell
                folder.mkdir()
                arm = self.arm if cell == CELLS[0] else None
                self.daemons[cell] = Daemon(folder, arm, cell_id=cell, connect=(self.router.endpoint,)).start()
            self.dashboard = DashboardProcess(tmp, "--connect", self.router.endpoint, "--operator")
            self.driver = chrome()
        except BaseException:
            self._kill_all()  # whatever started before the failure
            raise

    def close(self) -> None:
        """Quit the browser, stop the dashboard (exit 0), the daemons (exit 0), the router, the arm."""
        try:
            if self.driver is not None:
                self.driver.quit()
                self.driver = None
            if self.dashboard is not None:
                assert self.dashboard.stop() == 0, self.dashboard.log.read_text()
            for d in self.daemons.values():
                if d.alive():
                    assert d.stop() == 0, d.log.read_text()
        finally:
            self._kill_all()

    def _kill_all(self) -> None:
        """Kill fallback: the browser, the dashboard and the daemons still running; the router, the arm."""
        try:
            if self.driver is not None:
                self.driver.quit()
        finally:
            if self.dashboard is not None and self.dashboard.process.poll() is None:
                self.dashboard.process.kill()
            for d in self.daemons.values():
                if d.alive():
                    d.kill()
            self.router.stop()
            self.arm.close()

    def js(self, script: str, *args: Any) -> Any:
        """Run ``script`` (a function body) in the page."""
        return self.driver.execute_script(script, *args)

    def open(self, path: str) -> None:
        """Load a page of the dashboard."""
        assert self.dashboard is not None
        self.driver.get(self.dashboard.url + path)

    def no_console_errors(self) -> None:
        """The browser logged no error since the last check."""
        assert console_errors(self.driver) == []


@pytest.fixture(scope="module")
def fleet(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Fleet]:
    SCREENSHOTS.mkdir(parents=True, exist_ok=True)
    f = Fleet(tmp_path_factory.mktemp("fleet"))
    try:
        yield f
    finally:
        f.close()


def row_of(f: Fleet, selector: str) -> dict[str, str] | None:
    """The dataset of the first element matching ``selector``, or None."""
    return f.js("const r = document.querySelector(arguments[0]); return r ? Object.assign({}, r.dataset) : null;", selector)


def test_the_fleet_page_shows_every_cell_and_follows_a_job_on_each(fleet: Fleet) -> None:
    fleet.open("/")
    for cell in CELLS:
        until(lambda c=cell: (row_of(fleet, f'tr[data-cell="{c}"]') or {}).get("state") == "running", 20, f"{cell} running")
    clients = {cell: d.client() for cell, d in fleet.daemons.items()}
    try:
        for cell, client in clients.items():
            assert client.submit(job(SQUARE_30, id=f"fleet-{cell}", drawing_speed_mm_s=10.0)) == {"id": f"fleet-{cell}", "state": "queued"}
        seen: dict[str, set[float]] = {cell: set() for cell in CELLS}

        def every_cell_advanced() -> bool:
            for cell in CELLS:
                row = row_of(fleet, f'tr[data-cell="{cell}"]') or {}
                if row.get("job") == f"fleet-{cell}" and row.get("fraction"):
                    seen[cell].add(float(row["fraction"]))
            return all(len(fractions) >= 3 for fractions in seen.values())

        until(every_cell_advanced, 40, "a job's progress on every cell")
        for cell, fractions in seen.items():
            assert 0.0 <= min(fractions) < max(fractions) <= 1.0, (cell, fractions)
        fleet.driver.save_screenshot(str(SCREENSHOTS / "fleet.png"))
        for cell, client in clients.items():  # once the job ends, the row shows the cell idle
            assert client.follow(f"fleet-{cell}", timeout_s=60)["state"] in ("done", "failed")
            until(lambda c=cell: (row_of(fleet, f'tr[data-cell="{c}"]') or {}).get("job") == "", 10, f"{cell} idle")
    finally:
        for client in clients.values():
            client.close()
    fleet.no_console_errors()


def test_the_cell_page_shows_a_job_within_a_second_then_draws_it(fleet: Fleet) -> None:
    cell, job_id = CELLS[0], "drawn-1"
    fleet.open(f"/cell/{cell}")
    until(lambda: (row_of(fleet, "#state") or {}).get("state") == "running", 20, "the cell page's state")
    with fleet.daemons[cell].client() as client:
        queued: queue.SimpleQueue[float] = queue.SimpleQueue()
        client.subscribe(client.keys.job_status(job_id),
                         lambda _k, doc: queued.put(time.monotonic()) if doc["state"] == "queued" else None)
        assert client.submit(LOGO_JOB(job_id))["state"] == "queued"
        queued_at = queued.get(timeout=10)
        until(lambda: row_of(fleet, f'tr[data-job="{job_id}"]'), 5, "the job's row", poll_s=0.01)
        assert time.monotonic() - queued_at < 1.0
        samples: list[tuple[float, float, float]] = []

        def advanced() -> bool:
            progress = row_of(fleet, "#progress") or {}
            tool = row_of(fleet, "#tool") or {}
            if progress.get("job") == job_id and progress.get("fraction") and tool.get("x"):
                sample = (float(progress["fraction"]), float(tool["x"]), float(tool["y"]))
                if not samples or sample != samples[-1]:
                    samples.append(sample)
            return len(samples) >= 8 and 0.3 < samples[-1][0] < 0.9

        until(advanced, 40, "progress and tool position while drawing")
        fleet.driver.save_screenshot(str(SCREENSHOTS / "cell-midjob.png"))
        fractions = [s[0] for s in samples]
        assert fractions == sorted(fractions) and fractions[-1] > fractions[0]
        positions = {(round(x, 1), round(y, 1)) for _f, x, y in samples}
        assert len(positions) >= 4, positions
        # the marker is where the tool is: on the plane, near the 25 mm logo (its start point included)
        assert all(abs(x) < 60 and abs(y) < 60 for _f, x, y in samples), samples
        final = client.follow(job_id, timeout_s=60)["state"]  # done; failed if the loaded machine stalled the arm
        assert final in ("done", "failed")
    until(lambda: (row_of(fleet, f'tr[data-job="{job_id}"]') or {}).get("state") == final, 5, f"{final} on the page")
    fleet.no_console_errors()


def test_the_pages_tool_position_is_the_forward_kinematics_of_the_plans_robot(fleet: Fleet) -> None:
    """The page's D-H product (static/kinematics.js) against planning's FK, on joints it did not pick."""
    assert fleet.dashboard is not None
    plan = fleet.dashboard.get(f"/api/cell/{CELLS[0]}/jobs/drawn-1/plan")["plan"]
    fleet.open(f"/cell/{CELLS[0]}")
    robot = load_robot(plan["robot"]["name"])
    plane = WorkPlane(np.array(plan["work_plane"]["origin_mm"]), np.array(plan["work_plane"]["rotation"]))
    rng = np.random.default_rng(14)
    q = rng.uniform(robot.limits.q_min, robot.limits.q_max, size=(200, 6))
    q[0] = robot.home_q
    on_page = np.array(fleet.js("const f = planeLocator(arguments[0]); return arguments[1].map(f);", plan, q.tolist()))
    reference = plane.to_plane(Kinematics(robot).fk(q)[:, :3, 3])
    np.testing.assert_allclose(on_page, reference, atol=1e-6)
    fleet.no_console_errors()


def test_a_finished_job_page_shows_its_plan_report(fleet: Fleet) -> None:
    fleet.open(f"/cell/{CELLS[0]}/job/drawn-1")
    until(lambda: fleet.js("return document.body.dataset.loaded"), 10, "the job page loaded")
    text = fleet.js("return document.body.innerText")
    with fleet.daemons[CELLS[0]].client() as client:
        info = client.info("drawn-1")
    for words in ("free travel", "cycle time", "max deviation", "validation", "passed", "velocity",
                  info["state"], info["execution"]["reason"], str(info["execution"]["sent"])):
        assert words in text, words
    fleet.driver.save_screenshot(str(SCREENSHOTS / "job-done.png"))
    fleet.no_console_errors()


def shown_speed(f: Fleet) -> tuple[float, float, float] | None:
    """The cell page's (speed %, progress fraction, ETA s) of its running job, from one render."""
    speed, progress = row_of(f, "#speed") or {}, row_of(f, "#progress") or {}
    if not (speed.get("percent") and progress.get("fraction") and progress.get("eta")):
        return None
    return float(speed["percent"]), float(progress["fraction"]), float(progress["eta"])


def test_the_operator_slows_the_running_job_from_the_page(fleet: Fleet) -> None:
    """-10 % five times mid-job: the page shows 50 % and the ETA at that speed (the plan's
    remaining time, doubled); 100 % brings it back. The setpoints the arm recorded keep the limits."""
    cell, job_id = CELLS[0], "slowed-1"
    fleet.open(f"/cell/{cell}")
    until(lambda: (row_of(fleet, "#state") or {}).get("state") == "running", 20, "the cell page's state")
    assert fleet.js("return [...document.querySelectorAll('#speed-control button')].map((b) => b.dataset.speed)") == \
        ["down", "up", "full"]
    first = len(fleet.arm.recorded_setpoints())  # the cell is idle: what follows is this job's
    button = "return document.querySelector('#speed-control button[data-speed=\"' + arguments[0] + '\"]')"
    with fleet.daemons[cell].client() as client:
        statuses: queue.SimpleQueue[dict[str, Any]] = queue.SimpleQueue()
        client.subscribe(client.keys.job_status(job_id), lambda _k, doc: statuses.put(doc))
        assert client.submit(LOGO_JOB(job_id))["state"] == "queued"

        def drawing() -> tuple[float, float, float] | None:
            shown = shown_speed(fleet)
            if shown and 0.1 < shown[1] < 0.4 and fleet.js(button + ".disabled === false", "down"):
                return shown
            return None

        before = until(drawing, 40, "the job drawing, its speed buttons enabled")
        assert before[0] == pytest.approx(100.0)
        for percent in (90.0, 80.0, 70.0, 60.0, 50.0):
            fleet.js(button + ".click()", "down")
            until(lambda p=percent: (shown_speed(fleet) or (0.0,))[0] == pytest.approx(p), 10, f"{percent} % on the page")
            assert (row_of(fleet, "#speed-result") or {}).get("status") == "200"
        slowed = shown_speed(fleet)
        assert slowed is not None
        fleet.driver.save_screenshot(str(SCREENSHOTS / "cell-speed-50.png"))
        # the ETA grew, and is the plan's remaining time at half speed: eta / (1 - fraction) is the
        # plan's whole duration over the speed (cell/executor.py's progress), twice what it was
        assert slowed[2] > before[2]
        assert slowed[2] / (1 - slowed[1]) == pytest.approx(2 * before[2] / (1 - before[1]), rel=1e-9)
        assert "speed 50 %" in fleet.js("return document.getElementById('progress').textContent")

        def a_tenth_later() -> tuple[float, float, float] | None:
            shown = shown_speed(fleet)
            return shown if shown and shown[1] > slowed[1] + 0.1 else None

        held = until(a_tenth_later, 30, "a tenth of the plan drawn at 50 %")
        assert held[0] == pytest.approx(50.0)  # a tenth of the plan at half speed: a tenth more setpoints
        fleet.js(button + ".click()", "full")
        until(lambda: (shown_speed(fleet) or (0.0,))[0] == pytest.approx(100.0), 10, "100 % on the page")
        final = client.follow(job_id, timeout_s=90)
        assert final["state"] == "done", final
    reported = []
    while not statuses.empty():
        reported.append(statuses.get())
    setpoints = max(d["progress"]["setpoints"] for d in reported if d.get("progress"))
    recorded = np.array([r.joints_rad for r in fleet.arm.recorded_setpoints()[first:]])
    assert len(recorded) > 1.1 * setpoints  # slowed (see held above)
    assert_recorded_within_limits(recorded)
    fleet.no_console_errors()
    # the server's refusals: a body that is no percentage (400), the daemon's through it (422)
    assert fleet.dashboard is not None
    headers = {"X-Tracecell-CSRF": fleet.dashboard.get("/api/session")["csrf"], "Content-Type": "application/json"}
    url = f"/api/cell/{cell}/jobs/{job_id}/speed"
    for body, status, error in ((b"{}", 400, "invalid_speed"), (b"fifty", 400, "invalid_speed"),
                                (b'{"percent": true}', 400, "invalid_speed"), (b'{"percent": 5}', 422, "invalid_speed"),
                                (b'{"percent": 50}', 422, "not_running")):
        code, reply = fleet.dashboard.post(url, headers, body)
        assert (code, reply["error"]) == (status, error), (body, code, reply)


def test_the_operator_uploads_a_drawing_then_cancels_it_from_the_page(fleet: Fleet, tmp_path: Path) -> None:
    cell = CELLS[1]
    fleet.open(f"/cell/{cell}")
    until(lambda: fleet.js("return !document.getElementById('operator').hidden"), 10, "the operator's form")
    form = fleet.driver.find_element
    drawing = tmp_path / "square.svg"  # a 30 mm square, drawn in ~12 s
    drawing.write_text('<svg xmlns="http://www.w3.org/2000/svg" width="40mm" height="40mm" viewBox="0 0 40 40">'
                       '<rect x="5" y="5" width="30" height="30" fill="none" stroke="black"/></svg>')
    form("id", "f-picture").send_keys(str(drawing))
    form("id", "f-width").send_keys("40")
    form("id", "f-ox").send_keys("3")
    form("id", "f-speed").send_keys("10")
    fleet.js("document.getElementById('f-method').value = 'greedy'")
    form("id", "submit").click()
    result = until(lambda: row_of(fleet, "#submit-result[data-status]"), 10, "the submission's reply")
    assert result["status"] == "200", fleet.js("return document.getElementById('submit-result').textContent")
    job_id = fleet.js("return document.getElementById('submit-result').textContent").removeprefix("queued as ")
    with fleet.daemons[cell].client() as client:
        request = client.info(job_id)["request"]
        assert {k: request["placement"][k] for k in ("width_mm", "origin_mm")} == {"width_mm": 40.0, "origin_mm": [3.0, 0.0]}
        assert (request["drawing_speed_mm_s"], request["method"], request["picture"]["format"]) == (10.0, "greedy", "svg")
        until(lambda: (row_of(fleet, f'tr[data-job="{job_id}"]') or {}).get("state") == "running", 60, "running")
        fleet.js("document.querySelector(arguments[0]).click()", f'button.cancel[data-job="{job_id}"]')
        assert client.follow(job_id, timeout_s=30)["state"] == "cancelled"
        until(lambda: (row_of(fleet, f'tr[data-job="{job_id}"]') or {}).get("state") == "cancelled", 5, "cancelled on the page")
    assert fleet.js("return document.querySelector(arguments[0])", f'button.cancel[data-job="{job_id}"]') is None
    fleet.no_console_errors()


def test_a_hung_cell_is_shown_stale_then_lost_within_its_lease(fleet: Fleet) -> None:
    """SIGSTOP: the heartbeat stops at once (stale after three periods), the token stays until the
    router's lease on the frozen session runs out."""
    fleet.open("/")
    cell = CELLS[1]
    hung = fleet.daemons[cell]
    assert hung.process is not None
    until(lambda: (row_of(fleet, f'tr[data-cell="{cell}"]') or {}).get("state") == "running", 20, "running")
    stopped_at = time.monotonic()
    hung.process.send_signal(signal.SIGSTOP)
    try:
        until(lambda: (row_of(fleet, f'tr[data-cell="{cell}"]') or {}).get("state") == "stale", 5, "stale")
        until(lambda: (row_of(fleet, f'tr[data-cell="{cell}"]') or {}).get("state") == "lost", LEASE_S + 5, "lost")
        assert time.monotonic() - stopped_at > 0.6  # three heartbeat periods of 0.2 s at least
    finally:
        hung.kill()  # SIGKILL ends a stopped process too
    fleet.no_console_errors()


def test_a_killed_cell_is_shown_lost_within_its_lease(fleet: Fleet) -> None:
    fleet.open("/")
    victim = fleet.daemons[CELLS[2]]
    until(lambda: (row_of(fleet, f'tr[data-cell="{CELLS[2]}"]') or {}).get("state") == "running", 20, "running")
    killed_at = time.monotonic()
    victim.kill()
    until(lambda: (row_of(fleet, f'tr[data-cell="{CELLS[2]}"]') or {}).get("state") == "lost", LEASE_S, "lost")
    assert time.monotonic() - killed_at < LEASE_S
    for cell, daemon in fleet.daemons.items():  # the others are shown as they are
        if daemon.alive():
            assert (row_of(fleet, f'tr[data-cell="{cell}"]') or {}).get("state") == "running", cell
    fleet.driver.save_screenshot(str(SCREENSHOTS / "fleet-lost.png"))
    fleet.no_console_errors()
