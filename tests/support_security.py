"""Helpers for the secure set-up tests (docs/security.md): a cell folder with TLS material made by
scripts/make_cell_certs.sh, users.txt and copies of the shipped secure Zenoh configs; the site
router as a real process (``tracecell router --config ... --listen ...``: Zenoh in router mode,
its refusals in its log); the daemon as a client of it; client sessions of a given user.
Everything on 127.0.0.1, multicast off; every session and process is closed by its owner.
"""

from __future__ import annotations

import json
import os
import re
import secrets
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import zenoh

from cell.client import CellClient
from cell.keys import CellKeys
from drivers.sim import SimulatedArm
from support_daemon import KEYS, ROOT, Daemon
from support_wait import until

ROLES = ("operator", "viewer", "guest")  # guest: a valid user in users.txt with no policy
DAEMON_PASSWORD = "change-me-daemon"  # the placeholder of config/zenoh-secure.json5
# What the router logs: warnings (a client without a certificate), every access-control decision
# (trace) and the handshake's authentication failures (debug).
ROUTER_LOG = ("warn,zenoh::net::routing::interceptor::access_control=trace,"
              "zenoh_transport::unicast::establishment=debug")
# How each kind of refusal reads in the router's log (zenoh 1.10), by cause.
REFUSAL_MARKERS = {
    "acl": "is unauthorized to",                      # trace: <zid> on ...+Username(u)+... is unauthorized to Query (ingress) on <key>
    "no_policy": "did not match any configured ACL subject",  # info: an authenticated user with no role
    "password": "Invalid password",                   # debug: a known user, a wrong password
    "no_credentials": "Expected extension",           # debug: no user/password at all
    "no_certificate": "peer sent no certificates",    # warn: mutual TLS without a client certificate
    "other_ca": "invalid peer certificate: BadSignature",  # warn: a client certificate of another CA
    "plain_tcp": "received corrupt message of type InvalidContentType",  # warn: a tcp link to the TLS port
}


def make_certs(folder: Path, *names: str, reissue_router: bool = False) -> str:
    """scripts/make_cell_certs.sh into ``folder`` for loopback (the router's SAN), with client
    certificates for ``names``; its output."""
    done = subprocess.run(
        [str(ROOT / "scripts" / "make_cell_certs.sh"), *(["--reissue-router"] if reissue_router else []),
         str(folder), "DNS:localhost,IP:127.0.0.1", *names],
        check=True, capture_output=True, text=True,
    )
    return done.stdout


def make_cell_folder(folder: Path) -> dict[str, str]:
    """TLS material, users.txt and the shipped secure configs in ``folder``; the role passwords."""
    folder.mkdir(parents=True, exist_ok=True)
    make_certs(folder / "tls", "daemon", *ROLES)
    passwords = {role: secrets.token_urlsafe(12) for role in ROLES}
    users = folder / "users.txt"
    users.write_text("".join(f"{u}:{p}\n" for u, p in {"daemon": DAEMON_PASSWORD, **passwords}.items()))
    users.chmod(0o600)
    for name in ("zenoh-secure.json5", "zenoh-router-secure.json5"):
        shutil.copy(ROOT / "config" / name, folder / name)
    return passwords


def client_config(
    folder: Path, endpoint: str, user: str | None, password: str | None,
    cert: str | None = "operator", mode: str = "client", cert_folder: Path | None = None,
) -> zenoh.Config:
    """An operator's/viewer's session config as in docs/security.md: mutual TLS with ``cert``'s
    certificate (None: none; from ``cert_folder``, default the cell's ``folder/tls``),
    user/password (None: none), connect to the router only."""
    config = zenoh.Config()
    config.insert_json5("mode", json.dumps(mode))
    config.insert_json5("connect/endpoints", json.dumps([endpoint]))
    config.insert_json5("listen/endpoints", "[]")
    config.insert_json5("scouting/multicast/enabled", "false")
    tls: dict[str, object] = {"root_ca_certificate": str(folder / "tls" / "ca.crt")}
    if cert is not None:
        certs = cert_folder or folder / "tls"
        tls.update(enable_mtls=True, connect_certificate=str(certs / f"{cert}.crt"),
                   connect_private_key=str(certs / f"{cert}.key"))
    config.insert_json5("transport/link/tls", json.dumps(tls))
    if user is not None:
        config.insert_json5("transport/auth/usrpwd", json.dumps({"user": user, "password": password}))
    return config


def SecureClient(keys: CellKeys, config: zenoh.Config, timeout_s: float = 10.0) -> CellClient:
    """A :class:`CellClient` on a session opened with ``config``; raises ``zenoh.ZError`` when a
    client-mode session is refused."""
    return CellClient(keys, [], timeout_s, config=config)


class Router:
    """The site router: a process running Zenoh in router mode with the folder's
    zenoh-router-secure.json5, listening on ``endpoint``; its log in ``folder/router.log``."""

    def __init__(self, folder: Path, endpoint: str, operator_password: str) -> None:
        self.folder = folder
        self.endpoint = endpoint
        self.log = folder / "router.log"
        self._probe = lambda: client_config(folder, endpoint, "operator", operator_password)
        self.process: subprocess.Popen[bytes] | None = None

    def start(self, timeout_s: float = 15.0) -> Router:
        """Start the process; return once an operator session opens on it."""
        env = {**os.environ, "PYTHONPATH": f"{ROOT}{os.pathsep}{ROOT / 'tests'}", "RUST_LOG": ROUTER_LOG}
        with self.log.open("ab") as log:
            self.process = subprocess.Popen(
                [sys.executable, "-m", "cell.cli", "router", "--config",
                 str(self.folder / "zenoh-router-secure.json5"), "--listen", self.endpoint],
                cwd=self.folder, env=env, stdout=log, stderr=subprocess.STDOUT,
            )
        process = self.process

        def operator_session_opens() -> bool:
            try:
                zenoh.open(self._probe()).close()
                return True
            except zenoh.ZError:
                assert process.poll() is None, self.log.read_text()
                return False

        until(operator_session_opens, timeout_s, "the router coming up")
        return self

    def stop(self, timeout_s: float = 10.0) -> int:
        """SIGTERM, and its exit code."""
        assert self.process is not None
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGTERM)
        return self.process.wait(timeout_s)

    def refusals(self) -> dict[str, list[str]]:
        """The router's log lines about refusals, by cause (:data:`REFUSAL_MARKERS`)."""
        lines = re.sub(r"\x1b\[[0-9;]*m", "", self.log.read_text(errors="replace")).splitlines()
        return {cause: [line for line in lines if marker in line] for cause, marker in REFUSAL_MARKERS.items()}


class SecureDaemon(Daemon):
    """The daemon process with the folder's zenoh-secure.json5, a client of the router (no listener);
    its own clients are operator sessions."""

    def __init__(self, folder: Path, router: Router, operator_password: str, arm: SimulatedArm | None = None) -> None:
        super().__init__(folder, arm, connect=(router.endpoint,))
        self.endpoint = router.endpoint
        self._operator = lambda: client_config(folder, router.endpoint, "operator", operator_password)
        toml = self.config.read_text()
        zenoh_lines = re.compile(r'^config = ".*"\nlisten = \[.*\]$', re.M)
        assert zenoh_lines.search(toml), toml
        self.config.write_text(zenoh_lines.sub(f'config = "{folder / "zenoh-secure.json5"}"', toml))

    def client(self, timeout_s: float = 10.0) -> CellClient:
        """An operator session on the cell (close it: use ``with``)."""
        return SecureClient(KEYS, self._operator(), timeout_s)
