"""The service behind zenoh's own security, as docs/service.md configures it: TLS and access control.

Real processes: ``cairn serve --zenoh-config FILE`` and clients with their own configuration files.
The TLS test makes a throwaway certificate authority with ``openssl`` (skipped without it).
"""

from __future__ import annotations

import json
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from library.client import ServiceClient
from library.errors import ServiceError, ServiceUnavailableError
from library.service import free_loopback_port

pytestmark = pytest.mark.slow


def _serve(tmp_path: Path, config: dict) -> tuple[subprocess.Popen, Path]:
    config_path = tmp_path / "serve.json5"
    config_path.write_text(json.dumps(config, indent=2), encoding="utf-8")
    log = tmp_path / "serve.log"
    with log.open("wb") as stream:
        process = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "cairn",
                "serve",
                "--library",
                str(tmp_path / "library.sqlite3"),
                "--zenoh-config",
                str(config_path),
            ],
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=stream,
        )
    return process, log


def _stop(process: subprocess.Popen) -> int:
    if process.poll() is None:
        process.send_signal(signal.SIGTERM)
        try:
            return process.wait(10)
        except subprocess.TimeoutExpired:
            process.kill()
    return process.wait(10)


def _wait_listed(client: ServiceClient, process: subprocess.Popen, timeout: float = 60.0) -> list:
    deadline = time.monotonic() + timeout
    while True:
        assert process.poll() is None, "cairn serve exited"
        try:
            return client.list(timeout=2.0)
        except ServiceError as error:  # not up yet: no token, or the token before the queryables
            assert error.code in ("unavailable", "timeout"), error
            assert time.monotonic() < deadline, "the service never answered"


def _openssl(*args: str, cwd: Path) -> None:
    subprocess.run(["openssl", *args], cwd=cwd, check=True, capture_output=True)


@pytest.mark.skipif(shutil.which("openssl") is None, reason="needs openssl to make certificates")
def test_a_tls_service_answers_tls_clients_only(tmp_path):
    _openssl("req", "-x509", "-newkey", "rsa:2048", "-nodes", "-keyout", "ca.key", "-out", "ca.pem",
             "-days", "2", "-subj", "/CN=cairn-test-ca", cwd=tmp_path)  # fmt: skip
    _openssl("req", "-newkey", "rsa:2048", "-nodes", "-keyout", "server.key", "-out", "server.csr",
             "-subj", "/CN=localhost", cwd=tmp_path)  # fmt: skip
    (tmp_path / "ext.cnf").write_text("subjectAltName=DNS:localhost,IP:127.0.0.1\n", encoding="utf-8")
    _openssl("x509", "-req", "-in", "server.csr", "-CA", "ca.pem", "-CAkey", "ca.key", "-CAcreateserial",
             "-out", "server.pem", "-days", "2", "-extfile", "ext.cnf", cwd=tmp_path)  # fmt: skip
    port = free_loopback_port()
    tls = {
        "listen_private_key": str(tmp_path / "server.key"),
        "listen_certificate": str(tmp_path / "server.pem"),
        "root_ca_certificate": str(tmp_path / "ca.pem"),
    }
    process, log = _serve(
        tmp_path,
        {
            "mode": "peer",
            "listen": {"endpoints": [f"tls/localhost:{port}"]},
            "transport": {"link": {"tls": tls}},
        },
    )
    client_config = tmp_path / "client.json5"
    client_config.write_text(
        json.dumps(
            {
                "mode": "peer",
                "connect": {"endpoints": [f"tls/localhost:{port}"]},
                "transport": {"link": {"tls": {"root_ca_certificate": str(tmp_path / "ca.pem")}}},
            }
        ),
        encoding="utf-8",
    )
    try:
        with ServiceClient(None, timeout=10.0, config_path=client_config) as client:
            assert _wait_listed(client, process) == []
        with (
            ServiceClient([f"tcp/127.0.0.1:{port}"], timeout=2.0) as plain,
            pytest.raises(ServiceUnavailableError),
        ):
            plain.list()
    finally:
        assert _stop(process) == 0, log.read_text(encoding="utf-8", errors="replace")


def test_access_control_denies_plan_queries_and_allows_the_library(tmp_path):
    port = free_loopback_port()
    process, log = _serve(
        tmp_path,
        {
            "mode": "peer",
            "listen": {"endpoints": [f"tcp/127.0.0.1:{port}"]},
            "access_control": {
                "enabled": True,
                "default_permission": "allow",
                "rules": [
                    {
                        "id": "no plans",
                        "permission": "deny",
                        "flows": ["ingress"],
                        "messages": ["query"],
                        "key_exprs": ["cairn/planner/plan"],
                    }
                ],
                "subjects": [{"id": "loopback", "interfaces": ["lo"]}],
                "policies": [{"rules": ["no plans"], "subjects": ["loopback"]}],
            },
        },
    )
    try:
        with ServiceClient([f"tcp/127.0.0.1:{port}"], timeout=10.0) as client:
            assert _wait_listed(client, process) == []
            with pytest.raises(ServiceError) as caught:
                client.plan(packaged="flat", timeout=3.0)
            assert caught.value.code == "timeout"
    finally:
        assert _stop(process) == 0, log.read_text(encoding="utf-8", errors="replace")
    assert "planned in" not in log.read_text(encoding="utf-8")
