"""Hostile and careless input against the real processes: every ``cairn`` command and every queryable.

Each CLI case runs the real command in a subprocess and must exit with its documented code, print one
``error:`` line and no traceback. Each query case goes to a real ``cairn serve`` (storing off) from a
plain zenoh session and must be answered with a JSON error whose code is not ``internal``. The inputs
are those of issue 11 (huge integers, deep nesting, huge or far scenarios, tiny sample times, seeds
beyond 64 bits, non-ASCII digits, unchecked motions, ...) and their neighbours.
"""

from __future__ import annotations

import json
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import pytest

from library.service import KEY_MOTION_PREFIX, KEY_MOTIONS, KEY_PLAN

from .conftest import SCENARIOS
from .service_helpers import error_document, raw_session, service_process

pytestmark = pytest.mark.slow

FLAT = (SCENARIOS / "flat.toml").read_text(encoding="utf-8")
GOAL = "base = [2.0, 0.0, 0.5, 0.0]"
assert GOAL in FLAT


def _flat_with(old: str, new: str) -> str:
    assert old in FLAT, old
    return FLAT.replace(old, new)


def _boxes(count: int) -> str:
    box = "\n[[terrain.boxes]]\ncenter = [{x:.2f}, 3.0, -0.15]\nsize = [0.1, 0.1, 0.3]\n"
    return FLAT + "".join(box.format(x=0.2 * i) for i in range(count))


BAD_SCENARIOS: dict[str, str | bytes] = {
    "int400": _flat_with(GOAL, f"base = [2.0, 0.0, 0.5, {'9' * 400}]"),
    "int5000": _flat_with(GOAL, f"base = [2.0, 0.0, 0.5, {'9' * 5000}]"),
    "deep": "deep = " + "[" * 5000 + "]" * 5000 + "\n" + FLAT,
    "far": _flat_with(GOAL, "base = [1e300, 0.0, 0.5, 0.0]"),
    "nan": _flat_with(GOAL, "base = [nan, 0.0, 0.5, 0.0]"),
    "boxes": _boxes(2500),
    "huge": FLAT + "#" * 1_100_000 + "\n",
    "dt": FLAT + "\n[planner]\nsample_dt = 1e-9\n",
    "binary": b"\xff\xfe\x00junk",
    "empty": "",
    "notoml": "this is = = not toml",
    "unknown": FLAT + "\ncolour = 'red'\n",
}


def _motion_document() -> dict:
    from library.motion import motion_to_dict
    from planner.pipeline import effective_settings, plan
    from scenarios.reader import resolve_scenario

    scenario = resolve_scenario("flat")
    return motion_to_dict(plan(scenario, effective_settings(scenario)).motion)


@pytest.fixture(scope="module")
def files(tmp_path_factory) -> dict[str, Path]:
    folder = tmp_path_factory.mktemp("hostile")
    paths: dict[str, Path] = {}
    for name, content in BAD_SCENARIOS.items():
        path = folder / f"{name}.toml"
        if isinstance(content, bytes):
            path.write_bytes(content)
        else:
            path.write_text(content, encoding="utf-8")
        paths[name] = path
    good = _motion_document()
    paths["motion"] = folder / "motion.json"
    paths["motion"].write_text(json.dumps(good), encoding="utf-8")
    bent = json.loads(json.dumps(good))
    bent["joint_positions"][len(bent["joint_positions"]) // 2][0] = 50.0  # a 50 rad joint
    bent["provenance"] = {}
    paths["bent"] = folder / "bent.json"
    paths["bent"].write_text(json.dumps(bent), encoding="utf-8")
    paths["deep_json"] = folder / "deep.json"
    paths["deep_json"].write_text("[" * 5000 + "]" * 5000, encoding="utf-8")
    paths["int_json"] = folder / "int.json"
    paths["int_json"].write_text(json.dumps(good).replace('"t": [', '"t": [' + "9" * 5000 + ", ", 1))
    paths["notjson"] = folder / "not.json"
    paths["notjson"].write_text("{this is not json", encoding="utf-8")
    paths["binary_json"] = folder / "binary.json"
    paths["binary_json"].write_bytes(b"\xff\xfe\x00")
    paths["dir"] = folder / "a_folder"
    paths["dir"].mkdir()
    paths["library"] = folder / "library.sqlite3"
    paths["missing"] = folder / "missing.json"
    return paths


@dataclass(frozen=True)
class Case:
    """A CLI case: ``cairn ARGS`` (``{name}`` is a file of the fixture) and its exit codes."""

    id: str
    args: tuple[str, ...]
    codes: tuple[int, ...] = (2,)


def _cases() -> list[Case]:
    cases = [Case(f"check-{name}", ("scenario", "check", f"{{{name}}}")) for name in BAD_SCENARIOS]
    cases += [
        Case(f"plan-{name}", ("plan", f"{{{name}}}", "--no-store"))
        for name in ("int400", "int5000", "deep", "far", "nan", "boxes", "huge", "dt", "binary", "empty")
    ]
    cases += [
        Case("plan-seed-2^64", ("plan", "flat", "--no-store", "--seed", "18446744073709551616")),
        Case("plan-seed-negative", ("plan", "flat", "--no-store", "--seed", "-1")),
        Case("plan-seed-text", ("plan", "flat", "--no-store", "--seed", "abc")),
        Case("plan-seed-superscript", ("plan", "flat", "--no-store", "--seed", "²")),
        Case("plan-time-limit-1e300", ("plan", "flat", "--no-store", "--time-limit", "1e300")),
        Case("plan-time-limit-nan", ("plan", "flat", "--no-store", "--time-limit", "nan")),
        Case("plan-time-limit-negative", ("plan", "flat", "--no-store", "--time-limit", "-1")),
        Case("plan-planner-unknown", ("plan", "flat", "--no-store", "--planner", "prm")),
        Case("plan-unknown-packaged", ("plan", "no_such_scenario", "--no-store")),
        Case("plan-missing-file", ("plan", "{missing}", "--no-store")),
        Case("plan-folder", ("plan", "{dir}", "--no-store")),
        Case("plan-library-in-proc", ("plan", "flat", "--library", "/proc/cairn.sqlite3"), (1, 2)),
        Case("plan-library-folder", ("plan", "flat", "--library", "{dir}")),
        Case("plan-library-not-sqlite", ("plan", "flat", "--library", "{motion}"), (1, 2)),
        Case("plan-bad-name", ("plan", "flat", "--name", "bad name", "--library", "{library}")),
        Case("validate-deep", ("validate", "{deep_json}", "flat")),
        Case("validate-int", ("validate", "{int_json}", "flat")),
        Case("validate-not-json", ("validate", "{notjson}", "flat")),
        Case("validate-binary", ("validate", "{binary_json}", "flat")),
        Case("validate-missing", ("validate", "{missing}", "flat")),
        Case("validate-folder", ("validate", "{dir}", "flat")),
        Case("validate-bad-scenario", ("validate", "{motion}", "{far}")),
        Case("validate-bent", ("validate", "{bent}", "flat"), (1,)),
        Case("import-bent", ("library", "import", "{bent}", "--library", "{library}")),
        Case("import-not-json", ("library", "import", "{notjson}", "--library", "{library}")),
        Case("import-deep", ("library", "import", "{deep_json}", "--library", "{library}")),
        Case("import-folder", ("library", "import", "{dir}", "--library", "{library}")),
        Case("import-missing", ("library", "import", "{missing}", "--library", "{library}")),
        Case("import-bad-scenario",
             ("library", "import", "{motion}", "--scenario", "{deep}", "--library", "{library}")),
        Case("show-version-0", ("library", "show", "flat@0", "--library", "{library}")),
        Case("show-version-negative", ("library", "show", "flat@-1", "--library", "{library}")),
        Case("show-version-huge", ("library", "show", "flat@99999999999999999999", "--library", "{library}")),
        Case("show-empty-name", ("library", "show", "", "--library", "{library}")),
        Case("show-bad-name", ("library", "show", "bad name", "--library", "{library}")),
        Case("show-unknown", ("library", "show", "nothing_here", "--library", "{library}")),
        Case("show-unknown-robot", ("library", "show", "flat", "--robot", "spot", "--library", "{library}")),
        Case("show-robot-long", ("library", "show", "flat", "--robot", "x" * 5000, "--library", "{library}")),
        Case("list-unknown-robot", ("library", "list", "--robot", "spot", "--library", "{library}")),
        Case("rm-unknown-robot", ("library", "rm", "flat", "--robot", "../go2", "--library", "{library}")),
        Case("rm-unknown", ("library", "rm", "nothing_here", "--library", "{library}")),
        Case("export-to-folder",
             ("library", "export", "nothing_here", "-o", "{dir}", "--library", "{library}")),
        Case("list-library-folder", ("library", "list", "--library", "{dir}")),
        Case("show-missing-library", ("library", "show", "flat", "--library", "{missing}")),
        Case("run-deep-motion", ("run", "flat", "--motion-file", "{deep_json}")),
        Case("run-missing-motion", ("run", "flat", "--motion-file", "{missing}")),
        Case("run-bad-scenario", ("run", "{int5000}", "--motion-file", "{motion}")),
        Case("run-wall-limit-negative", ("run", "flat", "--motion-file", "{motion}", "--wall-limit", "-1")),
        Case("run-mpc-rate-zero", ("run", "flat", "--motion-file", "{motion}", "--mpc-rate", "0")),
        Case("serve-workers-zero", ("serve", "--workers", "0")),
        Case("serve-workers-text", ("serve", "--workers", "many")),
        Case("serve-max-time-limit-huge", ("serve", "--max-time-limit", "1e9")),
        Case("serve-time-limit-negative", ("serve", "--time-limit", "-1")),
        Case("serve-queue-zero", ("serve", "--queue-size", "0")),
        Case("serve-bad-endpoint", ("serve", "--listen", "carrier-pigeon")),
        Case("serve-missing-config", ("serve", "--zenoh-config", "{missing}")),
        Case("serve-bad-config", ("serve", "--zenoh-config", "{notjson}")),
        Case("batch-seeds-negative", ("batch", "flat", "--seeds", "-1")),
        Case("batch-jobs-zero", ("batch", "flat", "--jobs", "0")),
        Case("batch-unknown-scenario", ("batch", "no_such_scenario")),
        Case("generate-seed-negative", ("scenario", "generate", "stones", "--seed", "-1")),
        Case("generate-unknown-family", ("scenario", "generate", "bench-nothing", "--seed", "0")),
        Case("generate-bad-difficulty",
             ("scenario", "generate", "stones", "--seed", "0", "--difficulty", "mad")),
        Case("unknown-command", ("fly",)),
    ]  # fmt: skip
    return cases


CASES = _cases()


def _run(case: Case, files: dict[str, Path]) -> tuple[Case, subprocess.CompletedProcess]:
    args = [arg.format(**{key: str(path) for key, path in files.items()}) for arg in case.args]
    done = subprocess.run(
        [sys.executable, "-m", "cairn", *args],
        capture_output=True,
        text=True,
        timeout=120,
        stdin=subprocess.DEVNULL,
        env={**__import__("os").environ, "CAIRN_LIBRARY": str(files["library"])},
    )
    return case, done


def test_the_table_is_large_enough():
    assert len(CASES) + len(QUERIES) >= 60
    assert len({case.id for case in CASES}) == len(CASES)


def test_every_command_refuses_hostile_input_with_one_line_and_no_traceback(files):
    with ThreadPoolExecutor(max_workers=2) as pool:
        results = list(pool.map(lambda case: _run(case, files), CASES))
    problems = []
    for case, done in results:
        if "Traceback" in done.stderr or "Traceback" in done.stdout:
            problems.append(f"{case.id}: a traceback:\n{done.stderr[-1500:]}")
        elif done.returncode not in case.codes:
            problems.append(f"{case.id}: exit {done.returncode}, expected {case.codes}: {done.stderr[-500:]}")
        elif done.returncode == 2 and "error:" not in done.stderr:
            problems.append(f"{case.id}: no 'error:' line: {done.stderr[-500:]}")
    assert not problems, "\n".join(problems)
    assert not files["missing"].exists()


QUERIES: list[tuple[str, str, str | bytes | None, str]] = [
    ("seed-superscript", f"{KEY_PLAN}?scenario=flat;seed=²", None, "bad_selector"),
    ("seed-13-digits", f"{KEY_PLAN}?scenario=flat;seed=1234567890123", None, "bad_selector"),
    ("seed-2^64", f"{KEY_PLAN}?scenario=flat;seed=18446744073709551616", None, "bad_selector"),
    ("seed-beyond-ompl", f"{KEY_PLAN}?scenario=flat;seed=4294967296", None, "bad_selector"),
    ("version-superscript", f"{KEY_MOTION_PREFIX}/flat?version=²", None, "bad_selector"),
    ("version-huge", f"{KEY_MOTION_PREFIX}/flat?version=99999999999999999999", None, "bad_selector"),
    ("version-zero", f"{KEY_MOTION_PREFIX}/flat?version=0", None, "bad_selector"),
    ("time-limit-1e300", f"{KEY_PLAN}?scenario=flat;time_limit=1e300", None, "bad_selector"),
    ("time-limit-1e9", f"{KEY_PLAN}?scenario=flat;time_limit=1e9", None, "bad_selector"),
    ("timeout-zero", f"{KEY_PLAN}?scenario=flat;timeout=0", None, "bad_selector"),
    ("timeout-huge", f"{KEY_PLAN}?scenario=flat;timeout=1e9", None, "bad_selector"),
    ("name-not-allowed", f"{KEY_PLAN}?scenario=flat;name=stepping_stones", None, "forbidden"),
    ("planner-long", f"{KEY_PLAN}?scenario=flat;planner={'x' * 5000}", None, "bad_selector"),
    ("motions-with-parameters", f"{KEY_MOTIONS}?x=1", None, "bad_selector"),
    ("motions-robot-long", f"{KEY_MOTIONS}?robot={'x' * 5000}", None, "bad_selector"),
    ("motions-robot-unicode", f"{KEY_MOTIONS}?robot=gö2", None, "bad_selector"),
    ("motion-robot-long", f"{KEY_MOTION_PREFIX}/flat?robot={'x' * 5000}", None, "bad_selector"),
    ("motion-robot-ampersand", f"{KEY_MOTION_PREFIX}/flat?robot=go2&version=1", None, "bad_selector"),
    ("motion-of-another-robot", f"{KEY_MOTION_PREFIX}/nothing_here?robot=go2", None, "unknown_motion"),
    ("unknown-motion", f"{KEY_MOTION_PREFIX}/nothing_here", None, "unknown_motion"),
    *[
        (f"payload-{name}", KEY_PLAN, content, "bad_scenario")
        for name, content in BAD_SCENARIOS.items()
        if name not in ("empty", "dt")
    ],
    ("payload-dt", KEY_PLAN, BAD_SCENARIOS["dt"], "bad_scenario"),
]


@pytest.fixture(scope="module")
def raw(tmp_path_factory):
    library_path = tmp_path_factory.mktemp("hostile-service") / "library.sqlite3"
    with service_process(library_path, extra_args=()) as (_, endpoint):
        session = raw_session(endpoint)
        try:
            yield session
        finally:
            session.close()


@pytest.mark.parametrize(
    ("selector", "payload", "code"), [q[1:] for q in QUERIES], ids=[q[0] for q in QUERIES]
)
def test_every_queryable_answers_hostile_input_with_its_error(raw, selector, payload, code):
    data = payload.encode("utf-8") if isinstance(payload, str) else payload
    replies = list(raw.get(selector, payload=data, timeout=30))
    assert len(replies) == 1, selector
    assert replies[0].err is not None, f"{selector}: expected {code}, got a reply"
    document = error_document(replies[0].err.payload.to_string())
    assert document["error"] == code, document


def test_a_reader_that_goes_away_ends_the_command_quietly():
    process = subprocess.Popen(
        [sys.executable, "-m", "cairn", "scenario", "generate", "bench-stones", "--seed", "0"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    process.stdout.close()  # as `cairn ... | head -0` would
    stderr = process.stderr.read().decode()
    assert process.wait(60) == 0 and "Traceback" not in stderr and "BrokenPipe" not in stderr, stderr
