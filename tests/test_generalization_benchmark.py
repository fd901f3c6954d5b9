"""Tests of benchmarks/generalization.py on synthetic records: aggregation, targets, tables (no planning)."""

from __future__ import annotations

import importlib.util
import io
import json
import sys
from pathlib import Path
from types import SimpleNamespace

import pytest
from rich.console import Console

from scenarios.families import FAMILIES, INFEASIBLE

PATH = Path(__file__).resolve().parent.parent / "benchmarks" / "generalization.py"


@pytest.fixture(scope="module")
def bench():
    spec = importlib.util.spec_from_file_location("generalization_benchmark", PATH)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up
    spec.loader.exec_module(module)
    yield module
    sys.modules.pop(spec.name, None)


def valid(bench, family: str, wall: float, margin: float = 0.05, leg: float | None = None, index: int = 0):
    return bench.PlanRecord(
        family=family,
        scenario=f"{family}_{index:02d}",
        seed=0,
        outcome=bench.VALID,
        stage=None,
        reason=None,
        wall_time_s=wall,
        min_com_margin_m=margin,
        min_torso_clearance_m=0.1,
        min_leg_clearance_m=leg,
    )


def failed(bench, family: str, wall: float, stage: str = "stances", outcome: str | None = None):
    return bench.PlanRecord(
        family=family,
        scenario=f"{family}_00",
        seed=1,
        outcome=outcome or bench.PLANNING_ERROR,
        stage=stage,
        reason="no crawl",
        wall_time_s=wall,
    )


def test_family_stats_aggregates_per_family(bench) -> None:
    records = [
        valid(bench, "steps", 1.0, margin=0.04, leg=0.02),
        valid(bench, "steps", 3.0, margin=0.03),
        failed(bench, "steps", 12.0),
        failed(bench, "steps", 2.0, stage="refinement"),
        failed(bench, "steps", 5.0),
        valid(bench, "stones", 2.0),
        failed(bench, "infeasible", 4.0),
    ]
    execution = bench.ExecutionRecord("steps", "steps_00", 0, True, None, None, 20.0, 9.0)
    rows = bench.family_stats(records, [execution])
    assert [r.family for r in rows] == ["steps", "stones"]  # the infeasible family has its own row
    steps = rows[0]
    assert (steps.runs, steps.valid, steps.valid_fraction) == (5, 2, 0.4)
    assert steps.wall_median_s == 3.0 and steps.wall_max_s == 12.0 and steps.over_limit == 1
    assert steps.wall_p95_s == pytest.approx(10.6)  # numpy's linear interpolation of [1, 2, 3, 5, 12]
    assert steps.min_com_margin_m == 0.03  # over the valid plans only
    assert steps.min_leg_clearance_m == 0.02
    assert steps.failures == {"stances": 2, "refinement": 1}
    assert (steps.executed, steps.execution_successes) == (1, 1)
    assert rows[1].min_leg_clearance_m is None and rows[1].failures == {}


def test_infeasible_stats(bench) -> None:
    records = [
        failed(bench, "infeasible", 3.0),
        failed(bench, "infeasible", 11.0, stage="pose_path"),
        failed(bench, "infeasible", 1.0, stage="error", outcome=bench.ERROR),
        valid(bench, "infeasible", 2.0),
        valid(bench, "steps", 50.0),
    ]
    stats = bench.infeasible_stats(records)
    assert (stats.runs, stats.planning_errors, stats.within_limit) == (4, 2, 1)
    assert (stats.plans, stats.errors, stats.wall_max_s) == (1, 1, 11.0)
    assert stats.failures == {"pose_path": 1, "stances": 1}
    assert bench.infeasible_stats([valid(bench, "steps", 1.0)]) is None


def test_targets_met_and_not_met(bench) -> None:
    good = [valid(bench, "steps", 1.0, index=i) for i in range(50)] + [valid(bench, "gaps", 2.0)]
    infeasible = bench.infeasible_stats([failed(bench, "infeasible", 2.0)])
    targets = bench.assess(bench.family_stats(good), infeasible)
    assert [t.met for t in targets] == [True, True, True, True]
    assert targets[0].measured == "51/51 = 100.0%"

    mixed = [*good, failed(bench, "gaps", 12.0)]  # 51/52 = 98.1 % overall, gaps at 50 %
    targets = bench.assess(bench.family_stats(mixed), None)
    assert [t.met for t in targets] == [True, False, False, None]
    assert "gaps" in targets[1].measured and "1 of 52" in targets[2].measured
    assert targets[3].measured == "not run"

    slow = bench.infeasible_stats([failed(bench, "infeasible", 10.5)])
    assert bench.assess([], slow)[-1].met is False
    assert [t.met for t in bench.assess([], None)] == [None, None, None, None]


def test_leg_clearance_reads_what_the_validator_has(bench) -> None:
    assert bench.leg_clearance(SimpleNamespace()) == (None, {})
    assert bench.leg_clearance(SimpleNamespace(min_leg_clearance_m=0.03)) == (0.03, {})
    groups = {"hip": 0.2, "shank": 0.01, "foot": None}
    assert bench.leg_clearance(SimpleNamespace(min_leg_clearance_m=groups)) == (
        0.01,
        {"hip": 0.2, "shank": 0.01},
    )
    both = SimpleNamespace(min_leg_clearance_m=0.04, leg_clearance_by_group_m={"thigh": 0.04})
    assert bench.leg_clearance(both) == (0.04, {"thigh": 0.04})


def test_records_check_their_fields(bench) -> None:
    with pytest.raises(ValueError, match="outcome"):
        failed(bench, "steps", 1.0, outcome="maybe")
    with pytest.raises(ValueError, match="stage"):
        bench.PlanRecord("steps", "steps_00", 0, bench.VALID, "stances", None, 1.0)
    with pytest.raises(ValueError, match="wall_time_s"):
        valid(bench, "steps", -1.0)


def test_tasks_and_the_execution_limit(bench) -> None:
    suite = bench.select_suite(2, ["steps", "infeasible"])
    assert [f for f, _ in suite] == ["steps", "steps", "infeasible", "infeasible"]
    tasks = bench.make_tasks(suite, range(3), execute=True, execute_limit=1)
    assert len(tasks) == 12
    assert [(t.scenario, t.seed) for t in tasks if t.execute] == [("steps_00", 0)]
    assert sum(t.execute for t in bench.make_tasks(suite, range(3), execute=True)) == 2  # not infeasible
    assert not any(t.execute for t in bench.make_tasks(suite, range(1, 3), execute=True))  # no seed 0
    with pytest.raises(ValueError, match="unknown families"):
        bench.select_suite(1, ["spiral"])
    assert {f for f, _ in bench.select_suite(1)} == {*FAMILIES, *INFEASIBLE}


def fake_worker(bench):
    def work(task):
        if task.family == "infeasible":
            record = failed(bench, task.family, 0.5, stage="stances")
            return bench.dataclasses.replace(record, scenario=task.scenario, seed=task.seed), None
        record = valid(bench, task.family, 1.0 + task.seed)
        record = bench.dataclasses.replace(record, scenario=task.scenario, seed=task.seed)
        run = bench.ExecutionRecord(task.family, task.scenario, task.seed, True, None, None, 1.0, 2.0)
        return record, run if task.execute else None

    return work


def test_run_tasks_keeps_the_order_and_reports_progress(bench) -> None:
    tasks = bench.make_tasks(bench.select_suite(1, ["gaps", "infeasible"]), range(2), execute=True)
    seen = []
    plans, runs = bench.run_tasks(
        tasks, 1, lambda task, plan, run: seen.append(task.seed), fake_worker(bench)
    )
    assert [(p.family, p.seed) for p in plans] == [
        ("gaps", 0),
        ("gaps", 1),
        ("infeasible", 0),
        ("infeasible", 1),
    ]
    assert len(runs) == 1 and seen == [0, 1, 0, 1]
    with pytest.raises(ValueError):
        bench.run_tasks(tasks, 0)


def test_render_and_json(bench) -> None:
    records = [valid(bench, "steps", 1.0), failed(bench, "steps", 2.0), failed(bench, "infeasible", 3.0)]
    rows, infeasible = bench.family_stats(records), bench.infeasible_stats(records)
    targets = bench.assess(rows, infeasible)
    out = io.StringIO()
    bench.render(Console(file=out, width=250), rows, infeasible, targets)
    text = out.getvalue()
    assert "steps" in text and "1/2" in text and "50%" in text
    assert "5.0 cm" in text and "not met" in text and "infeasible" in text
    leg_cells = [line for line in text.splitlines() if line.strip().startswith("│ steps")]
    assert leg_cells and " - " in leg_cells[0]  # no leg clearance from this validator
    document = bench.to_json(records, [], rows, infeasible, targets, {"seeds": 1})
    assert json.loads(json.dumps(document))["plans"][1]["stage"] == "stances"


def test_main_end_to_end_with_a_fake_planner(bench, monkeypatch, tmp_path, capsys) -> None:
    monkeypatch.setattr(bench, "run_task", fake_worker(bench))
    out = tmp_path / "runs.json"
    argv = [
        "--per-family",
        "1",
        "--seeds",
        "2",
        "--families",
        "steps,infeasible",
        "--execute",
        "--json",
        str(out),
    ]
    assert bench.main(argv) == 0
    document = json.loads(out.read_text())
    assert [p["scenario"] for p in document["plans"]] == [
        "steps_00",
        "steps_00",
        "infeasible_00",
        "infeasible_00",
    ]
    assert document["families"][0]["valid"] == 2 and document["infeasible"]["planning_errors"] == 2
    assert len(document["executions"]) == 1
    assert "closed loop (MPC)" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        bench.main(["--families", "spiral"])
