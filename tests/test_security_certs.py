"""scripts/make_cell_certs.sh: a second run keeps the CA, the router's certificate and every
existing client certificate, and only adds new names; --reissue-router replaces the router's."""

from __future__ import annotations

import subprocess
from pathlib import Path

from support_security import make_certs


def _subject_and_san(cert: Path) -> str:
    return subprocess.run(["openssl", "x509", "-in", str(cert), "-noout", "-subject", "-ext", "subjectAltName"],
                          check=True, capture_output=True, text=True).stdout


def test_rerun_only_adds_client_certificates_unless_the_router_is_reissued(tmp_path: Path) -> None:
    make_certs(tmp_path, "daemon", "operator")
    first = {f.name: f.read_bytes() for f in tmp_path.iterdir()}
    assert set(first) == {"ca.crt", "ca.key", "router.crt", "router.key", "daemon.crt", "daemon.key",
                          "operator.crt", "operator.key"}

    out = make_certs(tmp_path, "operator", "viewer")
    assert "router.crt: kept" in out and "operator.crt: kept" in out and "viewer.crt: new" in out
    second = {f.name: f.read_bytes() for f in tmp_path.iterdir()}
    assert {name: second[name] for name in first} == first  # nothing re-issued
    assert set(second) - set(first) == {"viewer.crt", "viewer.key"}
    subprocess.run(["openssl", "verify", "-CAfile", str(tmp_path / "ca.crt"), str(tmp_path / "viewer.crt"),
                    str(tmp_path / "router.crt")], check=True, capture_output=True)
    assert "CN = viewer" in _subject_and_san(tmp_path / "viewer.crt")

    out = make_certs(tmp_path, reissue_router=True)
    assert "router.crt: new" in out
    third = {f.name: f.read_bytes() for f in tmp_path.iterdir()}
    assert third["router.crt"] != first["router.crt"] and third["router.key"] != first["router.key"]
    assert {n: v for n, v in third.items() if not n.startswith("router.")} == {
        n: v for n, v in second.items() if not n.startswith("router.")}
    assert "IP Address:127.0.0.1" in _subject_and_san(tmp_path / "router.crt")
    subprocess.run(["openssl", "verify", "-CAfile", str(tmp_path / "ca.crt"), str(tmp_path / "router.crt")],
                   check=True, capture_output=True)
