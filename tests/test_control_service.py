"""``cairn control`` and ``cairn command`` end to end: a real controller process and zenoh session.

One module-scoped ``cairn control flat`` (MPC, lockstep) listens on a free loopback port, with a library
holding two pose primitives planned here (``crouch``, ``sway``), a world-frame and an unchecked copy of
``crouch``. The tests run in file order against it: idle and malformed commands, an execution with a
second one queued behind it, ``cairn command --wait`` through the command line, a full queue, and SIGTERM
last. Other controllers are stopped while they compose, and by SIGINT or SIGTERM while they execute one
composition and compose the next (two threads solving OSQP QPs at once).
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
import zenoh

from library.service import zenoh_config
from library.store import Library

from .service_helpers import endpoint_of, free_port

pytestmark = pytest.mark.slow

CONTROLLER_ID = "test-ctl"
KEY = f"cairn/controller/{CONTROLLER_ID}"
READY_TIMEOUT_S = 60.0


def _composition(name: str, *motions: str, scenario: str | None = None) -> str:
    lines = ['format = "cairn.composition/1"', f'name = "{name}"']
    if scenario is not None:
        lines.append(f'scenario = "{scenario}"')
    for motion in motions:
        lines += ["[[motions]]", f'motion = "{motion}"']
    return "\n".join(lines) + "\n"


@dataclasses.dataclass
class Controller:
    process: subprocess.Popen
    endpoint: str
    session: zenoh.Session
    log_path: Path
    library_path: Path
    states: list[dict]

    def log(self) -> str:
        return self.log_path.read_text(encoding="utf-8", errors="replace")


def _ask(session: zenoh.Session, selector: str, payload: bytes | None = None, timeout: float = 30.0):
    """``(answer, None)`` for a reply, ``(None, error document)`` for a ``reply_err``."""
    replies = list(session.get(selector, payload=payload, timeout=timeout))
    assert len(replies) == 1, f"{selector}: {len(replies)} replies"
    reply = replies[0]
    if reply.ok is not None:
        return json.loads(reply.ok.payload.to_string()), None
    document = json.loads(reply.err.payload.to_string())
    assert isinstance(document.get("error"), str) and isinstance(document.get("message"), str), document
    return None, document


def _status(controller: Controller, composition_id: int | None = None) -> dict:
    selector = f"{KEY}/status" + ("" if composition_id is None else f"?id={composition_id}")
    answer, error = _ask(controller.session, selector)
    assert error is None, error
    return answer


def _wait_finished(controller: Controller, composition_id: int, timeout_s: float = 60.0) -> dict:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        entry = _status(controller, composition_id)["composition"]
        if entry["state"] not in ("queued", "executing"):
            return entry
        time.sleep(0.1)
    raise AssertionError(
        f"composition {composition_id} did not finish within {timeout_s} s:\n{controller.log()}"
    )


@pytest.fixture(scope="module")
def library_path(tmp_path_factory) -> Path:
    from planner.pipeline import effective_settings, plan
    from scenarios.primitive_set import load_primitive

    path = tmp_path_factory.mktemp("control") / "library.sqlite3"
    with Library(path) as library:
        for name in ("crouch", "sway"):
            scenario = load_primitive(name)
            result = plan(scenario, effective_settings(scenario), name=name)
            library.store(result.motion, scenario=scenario, report=result.report)
        crouch = library.motion("crouch")
        world = dataclasses.replace(crouch, name="crouch_world", frame="world")
        library.store(world, scenario=load_primitive("crouch"))
        unchecked = dataclasses.replace(crouch, name="crouch_unchecked", scenario="nowhere")
        library.store(unchecked, unchecked=True)  # no scenario known: stored without validation
    return path


@contextlib.contextmanager
def _running_controller(library_path: Path, controller_id: str, kind: str = "mpc") -> Iterator[Controller]:
    """A ready ``cairn control flat`` subprocess and a zenoh session watching its state; killed at exit."""
    port = free_port()
    key = f"cairn/controller/{controller_id}"
    log_path = library_path.with_name(f"control-{port}.log")
    arguments = ["control", "flat", "--library", str(library_path), "--listen", endpoint_of(port)]
    arguments += ["--controller", kind]
    with log_path.open("wb") as log:
        process = subprocess.Popen(
            [sys.executable, "-m", "cairn", *arguments, "--id", controller_id],
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=log,
        )
    session = zenoh.open(zenoh_config((), [endpoint_of(port)], False))
    states: list[dict] = []
    lock = threading.Lock()

    def on_state(sample: zenoh.Sample) -> None:
        with lock:
            states.append(json.loads(sample.payload.to_string()))

    subscriber = session.declare_subscriber(f"{key}/state", on_state)
    try:
        deadline = time.monotonic() + READY_TIMEOUT_S
        while not any(r.ok is not None for r in session.liveliness().get(key, timeout=1.0)):
            assert process.poll() is None, (
                f"cairn control exited with {process.returncode}:\n{log_path.read_text()}"
            )
            assert time.monotonic() < deadline, f"cairn control was not up within {READY_TIMEOUT_S} s"
            time.sleep(0.1)
        yield Controller(process, endpoint_of(port), session, log_path, library_path, states)
    finally:
        if process.poll() is None:
            process.kill()
        process.wait(10)
        subscriber.undeclare()
        session.close()


@pytest.fixture(scope="module")
def controller(library_path):
    with _running_controller(library_path, CONTROLLER_ID) as running:
        yield running


def test_the_robot_stands_where_a_motion_planned_from_the_start_begins(library_path, robot):
    from controller.harness.control_service import standing_stance
    from scenarios.reader import resolve_scenario

    with Library(library_path, read_only=True) as library:
        crouch = library.motion("crouch")
    stance = standing_stance(robot, resolve_scenario("flat"))
    np.testing.assert_allclose(stance.configuration, crouch.configuration(0, robot), atol=1e-3)
    np.testing.assert_allclose(stance.foot_positions, crouch.foot_positions[0], atol=1e-5)


def test_a_fresh_controller_stands_publishes_and_refuses_malformed_commands(controller):
    first = _status(controller)
    assert first["state"] == "idle" and first["executing"] is None and first["queue"] == []
    assert first["last_report"] is None and first["fault"] is None
    time.sleep(0.5)
    second = _status(controller)
    assert second["time_s"] > first["time_s"], "the simulation does not run while idle"
    with_states = list(controller.states)
    assert with_states, "no state was published"
    assert set(with_states[-1]) == {"t", "base_position", "base_orientation", "joint_positions", "contact"}
    assert abs(with_states[-1]["base_position"][2] - 0.5) < 0.03 and all(with_states[-1]["contact"])

    execute = f"{KEY}/execute"
    malformed = [
        (b"\xff\xfe\x00 not text", "bad_request", "UTF-8"),
        (b"this is = not [toml", "bad_request", "<execute payload>"),
        (
            _composition("x", "crouch").replace("composition/1", "composition/2").encode(),
            "bad_request",
            "format",
        ),
        (b"", "bad_request", "empty"),
        (_composition("x", "no_such_motion").encode(), "unknown_motion", "no_such_motion"),
        (_composition("x", "crouch_world").encode(), "refused", "world frame"),
        (_composition("x", "crouch_unchecked").encode(), "refused", "unchecked"),
        (_composition("x", "crouch", scenario="stepping_stones").encode(), "refused", "stepping_stones"),
    ]
    for payload, code, named in malformed:
        answer, error = _ask(controller.session, execute, payload)
        assert answer is None, (payload, answer)
        assert error["error"] == code, (payload, error)
        assert named in error["message"], (payload, error)
    answer, error = _ask(controller.session, f"{KEY}/status?id=x")
    assert answer is None and error["error"] == "bad_request"
    answer, error = _ask(controller.session, f"{KEY}/status?id=1;id=2")
    assert answer is None and error["error"] == "bad_selector" and "'id' is given twice" in error["message"]
    assert controller.process.poll() is None
    after = _status(controller)
    assert after["state"] == "idle" and after["queue"] == [] and after["time_s"] > second["time_s"]


def test_an_execute_is_accepted_and_a_second_one_waits_composed_onto_its_end(controller):
    execute = f"{KEY}/execute"
    began = time.monotonic()
    first, error = _ask(controller.session, execute, _composition("down", "crouch").encode())
    answer_s = time.monotonic() - began
    assert error is None, error
    assert first["accepted"] is True and first["name"] == "down" and first["motions"] == ["crouch"]
    assert answer_s < 10.0, answer_s
    (junction,) = first["junctions"]
    assert junction["into"] == "crouch" and junction["strategy"] == "none"
    assert junction["cost"]["cost"] <= junction["threshold"]
    assert junction["gap"]["feet_m"] > 0.0  # onto the measured stance: the feet are where the robot put them

    second, error = _ask(controller.session, execute, _composition("sway", "sway", scenario="flat").encode())
    assert error is None, error
    (junction,) = second["junctions"]
    # Composed onto the end of the first one (its planned final stance), not onto where the robot is.
    assert junction["gap"] == {"torso_m": 0.0, "height_m": 0.0, "yaw_rad": 0.0, "feet_m": 0.0}
    assert second["goal"] == first["goal"]
    assert second["starts_at_s"] == pytest.approx(first["starts_at_s"] + first["duration_s"] + 1.0, abs=0.01)
    assert [item["id"] for item in second["queue"]][-1] == second["id"]

    status = _status(controller, second["id"])
    assert status["state"] == "executing" and status["executing"]["id"] == first["id"]
    assert [item["id"] for item in status["queue"]] == [second["id"]]
    assert status["composition"]["state"] == "queued"

    entry = _wait_finished(controller, first["id"])
    assert entry["state"] == "finished", entry
    report = entry["report"]
    assert report["format"] == "cairn.run/1" and report["success"] is True, report
    assert report["motions"] == ["crouch"] and report["composition"]["name"] == "down"
    assert report["goal_error"]["position_m"] < 0.1 and report["tracking"]["base_position_rmse_m"] < 0.03
    assert report["sim_time_s"] == pytest.approx(first["duration_s"] + 1.0, abs=0.01)
    entry = _wait_finished(controller, second["id"])
    assert entry["state"] == "finished" and entry["report"]["success"] is True, entry
    status = _status(controller)
    assert status["state"] == "idle" and status["last_report"]["run_id"] == f"{CONTROLLER_ID}-{second['id']}"
    assert status["fault"] is None, status["fault"]


def test_cairn_command_sends_a_composition_and_waits_for_its_outcome(controller, tmp_path):
    dance = tmp_path / "dance.toml"
    dance.write_text(_composition("dance", "crouch", "sway", scenario="flat"))
    command = [sys.executable, "-m", "cairn", "command", str(dance), "--connect", controller.endpoint]
    done = subprocess.run(
        [*command, "--wait", "--timeout", "60"], capture_output=True, text=True, timeout=120
    )
    assert done.returncode == 0, done.stdout + done.stderr + controller.log()
    assert "junctions of dance" in done.stdout and "success" in done.stdout, done.stdout

    unknown = tmp_path / "unknown.toml"
    unknown.write_text(_composition("unknown", "no_such_motion"))
    refused = subprocess.run(
        [*command[:4], str(unknown), "--connect", controller.endpoint, "--id", CONTROLLER_ID],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert refused.returncode == 2, refused.stdout + refused.stderr
    assert "unknown_motion" in refused.stderr and "no_such_motion" in refused.stderr, refused.stderr
    nobody = subprocess.run(
        [*command, "--id", "nobody", "--timeout", "1"], capture_output=True, text=True, timeout=60
    )
    assert nobody.returncode == 2 and "nobody" in nobody.stderr, nobody.stderr


def test_a_full_queue_is_busy_and_sigterm_stops_the_controller_cleanly(controller):
    from controller.harness.control_service import MAX_QUEUED

    payload = _composition("down", "crouch").encode()
    accepted = []
    for _ in range(MAX_QUEUED + 1):  # one executes at once, MAX_QUEUED wait
        answer, error = _ask(controller.session, f"{KEY}/execute", payload)
        assert error is None, error
        accepted.append(answer["id"])
    answer, error = _ask(controller.session, f"{KEY}/execute", payload)
    assert answer is None and error["error"] == "busy", error
    status = _status(controller)
    assert status["state"] == "executing" and len(status["queue"]) == MAX_QUEUED

    began = time.monotonic()
    controller.process.send_signal(signal.SIGTERM)
    code = controller.process.wait(10)
    stopped_s = time.monotonic() - began
    assert code == 0, controller.log()
    assert stopped_s < 2.0, stopped_s
    assert "stopped" in controller.log()
    assert not any(r.ok is not None for r in controller.session.liveliness().get(KEY, timeout=1.0))


def test_sigterm_while_a_command_is_composed_answers_it_and_stops_cleanly(library_path):
    long = _composition("long", *["crouch"] * 64).encode()  # 64 junctions: seconds of composing
    with _running_controller(library_path, "test-stop") as running:
        answers: list = []
        sender = threading.Thread(
            target=lambda: answers.append(_ask(running.session, "cairn/controller/test-stop/execute", long))
        )
        sender.start()
        deadline = time.monotonic() + 30
        while "composing long: junction 2 " not in running.log():
            assert time.monotonic() < deadline, running.log()
            time.sleep(0.05)
        began = time.monotonic()
        running.process.send_signal(signal.SIGTERM)
        code = running.process.wait(10)
        stopped_s = time.monotonic() - began
        sender.join(30)
    assert code == 0 and stopped_s < 2.0, (code, stopped_s)
    assert answers and answers[0][0] is None and answers[0][1]["error"] == "shutting_down", answers


def _threads_not_blocking_stop_signals(pid: int) -> list[int]:
    """The threads of process ``pid`` but its main one that do not block SIGINT and SIGTERM (Linux)."""
    mask = (1 << (signal.SIGINT - 1)) | (1 << (signal.SIGTERM - 1))
    open_threads = []
    for task in Path(f"/proc/{pid}/task").iterdir():
        status = (task / "status").read_text()
        blocked = int(next(line for line in status.splitlines() if line.startswith("SigBlk")).split()[1], 16)
        if int(task.name) != pid and blocked & mask != mask:
            open_threads.append(int(task.name))
    return open_threads


def test_no_thread_of_a_running_controller_but_its_main_one_can_take_a_stop_signal(library_path):
    # OpenBLAS starts its threads at numpy's import: cairn.cli blocks the signals before, so a process's
    # SIGINT can only reach the main thread's sigtimedwait, never a solver's handler in another thread.
    with _running_controller(library_path, "test-masks") as running:
        assert _threads_not_blocking_stop_signals(running.process.pid) == []
        assert len(list(Path(f"/proc/{running.process.pid}/task").iterdir())) > 3  # zenoh's, BLAS's, ...


@pytest.mark.parametrize("kind", ["mpc", "tracking"])
@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_a_signal_stops_a_controller_while_it_executes_and_composes(library_path, kind, signum):
    key = f"cairn/controller/test-{kind}"
    first = _composition("first", "crouch", "sway", "crouch").encode()
    second = _composition("second", *["sway", "crouch"] * 12).encode()  # composed while the first runs
    with _running_controller(library_path, f"test-{kind}", kind) as running:
        _, error = _ask(running.session, f"{key}/execute", first)
        assert error is None, error
        deadline = time.monotonic() + 30
        while _ask(running.session, f"{key}/status")[0]["state"] != "executing":
            assert time.monotonic() < deadline, running.log()
            time.sleep(0.05)
        sender = threading.Thread(target=lambda: _ask(running.session, f"{key}/execute", second))
        sender.start()
        while "composing second: junction 4 " not in running.log():
            assert time.monotonic() < deadline, running.log()
            time.sleep(0.05)
        time.sleep(1.0)
        assert running.process.poll() is None and _ask(running.session, f"{key}/status")[0]["state"] == (
            "executing"
        )
        began = time.monotonic()
        running.process.send_signal(signum)
        try:
            code = running.process.wait(10)
        except subprocess.TimeoutExpired:
            code = None
        stopped_s = time.monotonic() - began
        sender.join(30)
    assert code == 0 and stopped_s < 2.0, (code, stopped_s, running.log()[-2000:])
    assert "stopped" in running.log()
