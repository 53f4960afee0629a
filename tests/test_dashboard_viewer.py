"""The dashboard with a viewer's credentials, in the secure set-up of docs/security.md (site router
with mutual TLS, passwords and access control; the real daemon a client of it): the cell page
follows a job in headless Chromium but has no cancel button, speed buttons or submit form, the
server refuses mutating calls (403), and a dashboard started with ``--operator`` on a viewer's
credentials cannot widen them: the router refuses its cancel and speed override, the job runs on
at full speed. Mutating calls without the CSRF token
or from another origin are refused."""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path

import pytest
from support_browser import chrome, console_errors, system_browser  # noqa: F401 (fixture)
from support_daemon import free_port, job, wait_state
from support_dashboard import DashboardProcess
from support_security import Router, SecureDaemon, make_cell_folder
from support_wait import until

pytestmark = pytest.mark.usefixtures("system_browser")
SLOW_SQUARE = [[-15.0, -15.0], [15.0, -15.0], [15.0, 15.0], [-15.0, 15.0]]  # at 2.5 mm/s: a stream of ~50 s


def viewer_zenoh_file(folder: Path, endpoint: str, password: str) -> Path:
    """A viewer's session file as docs/security.md describes it: client of the router, mutual
    TLS with the viewer's certificate, the viewer's user and password."""
    tls = folder / "tls"
    path = folder / "viewer-zenoh.json5"
    path.write_text(json.dumps({
        "mode": "client",
        "connect": {"endpoints": [endpoint]},
        "listen": {"endpoints": []},
        "scouting": {"multicast": {"enabled": False}},
        "transport": {
            "link": {"tls": {"root_ca_certificate": str(tls / "ca.crt"), "enable_mtls": True,
                             "connect_certificate": str(tls / "viewer.crt"), "connect_private_key": str(tls / "viewer.key")}},
            "auth": {"usrpwd": {"user": "viewer", "password": password}},
        },
    }))
    return path


class SecureSite:
    """Router, daemon, a viewer dashboard, a viewer dashboard wrongly started with --operator."""

    def __init__(self, folder: Path) -> None:
        passwords = make_cell_folder(folder)
        self.router = Router(folder, f"tls/127.0.0.1:{free_port()}", passwords["operator"]).start()
        self.daemon: SecureDaemon | None = None
        self.dashboards: list[DashboardProcess] = []
        self.daemon = SecureDaemon(folder, self.router, passwords["operator"]).start()
        viewer = viewer_zenoh_file(folder, self.router.endpoint, passwords["viewer"])
        (folder / "v").mkdir()
        (folder / "o").mkdir()
        self.viewer = DashboardProcess(folder / "v", "--zenoh", str(viewer), "--cell", "cell1")
        self.dashboards.append(self.viewer)
        self.posing = DashboardProcess(folder / "o", "--zenoh", str(viewer), "--cell", "cell1", "--operator")
        self.dashboards.append(self.posing)

    def close(self) -> None:
        try:
            for d in self.dashboards:
                assert d.stop() == 0, d.log.read_text()
            if self.daemon is not None and self.daemon.alive():
                assert self.daemon.stop() == 0, self.daemon.log.read_text()
        finally:
            if self.daemon is not None and self.daemon.alive():
                self.daemon.kill()
            self.router.stop()


@pytest.fixture(scope="module")
def site(tmp_path_factory: pytest.TempPathFactory) -> Iterator[SecureSite]:
    s = SecureSite(tmp_path_factory.mktemp("dashboard-secure"))
    try:
        yield s
    finally:
        s.close()


def test_a_viewer_sees_the_job_but_no_cancel_or_speed_buttons_and_cannot_use_them(site: SecureSite) -> None:
    assert site.daemon is not None
    driver = chrome()
    try:
        driver.get(site.viewer.url + "/cell/cell1")
        state = "return (document.querySelector('#state') || {dataset: {}}).dataset.state"
        until(lambda: driver.execute_script(state) == "running", 20, "the cell's state on the viewer's page")
        with site.daemon.client() as operator:
            assert operator.submit(job(SLOW_SQUARE, id="v-1", drawing_speed_mm_s=2.5))["state"] == "queued"
            wait_state(operator, "v-1", {"running"})
            row = "const r = document.querySelector('tr[data-job=\"v-1\"]'); return r && r.dataset.state"
            until(lambda: driver.execute_script(row) == "running", 10, "the job running on the viewer's page")
            assert driver.execute_script("return document.querySelectorAll('button.cancel').length") == 0
            speed = "return document.getElementById('speed').dataset.percent"
            until(lambda: driver.execute_script(speed) == "100", 10, "the job's speed on the viewer's page")
            assert driver.execute_script("return document.querySelectorAll('#speed-control button').length") == 0
            assert driver.execute_script("return document.getElementById('operator').hidden") is True
            assert "view" in driver.execute_script("return document.getElementById('role').textContent")

            for dashboard in (site.viewer, site.posing):
                csrf = dashboard.get("/api/session")["csrf"]
                for action, body in (("cancel", b""), ("speed", b'{"percent": 50}')):
                    status, reply = dashboard.post(f"/api/cell/cell1/jobs/v-1/{action}", {"X-Tracecell-CSRF": csrf}, body)
                    if dashboard is site.viewer:
                        assert status == 403 and "viewer" in reply["details"], (action, status, reply)
                    else:  # it asked, the router refused the viewer's query: no reply
                        assert status == 422 and reply["error"] == "no_reply", (action, status, reply)
            status, reply = site.posing.post("/api/cell/cell1/jobs/v-1/cancel", {})
            assert status == 403 and "CSRF" in reply["details"]
            csrf = site.posing.get("/api/session")["csrf"]
            status, reply = site.posing.post("/api/cell/cell1/jobs/v-1/cancel",
                                             {"X-Tracecell-CSRF": csrf, "Origin": "http://evil.example"})
            assert status == 403 and "cross-site" in reply["details"]
            assert operator.info("v-1")["state"] == "running"
            assert driver.execute_script(speed) == "100"  # the speed asked through the router never came
            assert operator.cancel("v-1")["cancel"] == "requested"
            assert operator.follow("v-1", timeout_s=30)["state"] == "cancelled"
        assert [e for e in console_errors(driver)] == []
    finally:
        driver.quit()
