"""The service and a client on either side of a zenoh router, as on several machines."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap

import pytest

from library.client import ServiceClient
from library.service import free_loopback_port

pytestmark = pytest.mark.slow

ROUTER = textwrap.dedent(
    """
    import json, signal, sys, threading, zenoh
    config = zenoh.Config()
    config.insert_json5("mode", '"router"')
    config.insert_json5("listen/endpoints", json.dumps([sys.argv[1]]))
    config.insert_json5("scouting/multicast/enabled", "false")
    session = zenoh.open(config)
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    print("up", flush=True)
    stop.wait()
    session.close()
    """
)


def test_client_lists_and_plans_through_a_router(tmp_path):
    router_endpoint = f"tcp/127.0.0.1:{free_loopback_port()}"
    router = subprocess.Popen(
        [sys.executable, "-c", ROUTER, router_endpoint], stdout=subprocess.PIPE, text=True
    )
    service = None
    try:
        assert router.stdout.readline().strip() == "up"
        env = {**os.environ, "CAIRN_LIBRARY": str(tmp_path / "lib.sqlite3")}
        service = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "cairn",
                "serve",
                "--listen",
                f"tcp/127.0.0.1:{free_loopback_port()}",
                "--connect",
                router_endpoint,
                "--allow-store",
            ],
            env=env,
            stderr=subprocess.PIPE,
            text=True,
        )
        with ServiceClient([router_endpoint], timeout=20.0) as client:
            assert client.list() == []
            motion = client.plan(packaged="flat", timeout=120.0)
            assert [entry["reference"] for entry in client.list()] == ["flat@1"]
            assert client.get("flat@1").t.shape == motion.t.shape
        service.send_signal(signal.SIGTERM)
        assert service.wait(timeout=20) == 0
    finally:
        for process in (service, router):
            if process is not None and process.poll() is None:
                process.terminate()
                try:
                    process.wait(timeout=10)
                except subprocess.TimeoutExpired:
                    process.kill()
