"""Tests of drake_bpo.model.solution: the CoBRA solution writer/reader, on the published BPO24 solution."""

from __future__ import annotations

import datetime
import json
from pathlib import Path
from typing import Any, Callable

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw

from drake_bpo.errors import SolutionError, UnsupportedError
from drake_bpo.model.solution import Solution, load_solution, solution_to_dict, write_solution
from drake_bpo.model.task import load_task
from tests.conftest import BPO24

EXAMPLE = BPO24 / "paper_results/sol_edge_case.json"
EXAMPLE_TASK = BPO24 / "tasks/base_opt/edge_case/mystic_field_hard_0.json"

pytestmark = pytest.mark.skipif(not EXAMPLE.is_file(), reason="BPO24 reference data not found")


def raw() -> dict[str, Any]:
    return json.loads(EXAMPLE.read_text())


def small_solution(**changes: Any) -> Solution:
    t = np.arange(5) * 0.01
    q = np.linspace(0.0, 1.0, 5)[:, None] * np.arange(1, 7)[None, :]
    fields: dict[str, Any] = dict(
        task_id="simple/PTP_1",
        X_WB=RigidTransform(RollPitchYaw(0.1, 0.2, 0.3), [0.5, -0.25, 0.0]),
        module_set="modrob-gen2",
        module_order=("105", "2", "GEP2010IL"),
        module_connection=[[0, "105_base", 1, "2_c_in"], [1, "2_c_out", 2, "gripper_in"]],
        base_connection=[[0, "base", 0]],
        t=t, q=q, dq=np.gradient(q, t, axis=0), ddq=np.zeros_like(q),
        goal2time={"1": 0.02, "2": 0.04},
        cost=0.04,
    )
    fields.update(changes)
    return Solution(**fields)


# ------------------------------------------------------------------------------------ the published file


def test_published_solution_loads():
    sol = load_solution(EXAMPLE)
    assert sol.task_id == "base_opt/edge_case/mystic_field_hard_0"
    assert sol.version == "2022" and sol.cost_function == "cyc"
    assert sol.module_set == "modrob-gen2"
    assert sol.module_order == ("105", "2", "2", "24", "2", "25", "1", "1", "1", "GEP2010IL")
    assert len(sol.module_connection) == 9 and sol.module_connection[-1] == [0, "105_base", 1, "2_c_in"]
    assert sol.base_connection == [[0, "base", 0]]
    assert sol.t.shape == (971,)
    assert sol.q.shape == sol.dq.shape == sol.ddq.shape == (971, 6)
    assert sol.n_dof == 6
    assert sol.duration == pytest.approx(9.7)
    assert sol.cost == pytest.approx(9.7)
    assert set(sol.goal2time) == {"Goal 0", "Goal 1", "Goal 2"}
    assert sol.goal2time["Goal 2"] == pytest.approx(9.7)
    np.testing.assert_allclose(sol.X_WB.translation(), [0.4665603638, -0.5593250394, -0.1947697401])
    np.testing.assert_allclose(sol.X_WB.GetAsMatrix4(), np.array(raw()["basePose"][0]), atol=1e-9)
    assert sol.author == ["Matthias Mayer"] and sol.date == "2024-08-07"
    assert sol.computation_time == -1.0 and sol.processor_name == ""
    assert "Random" in sol.tags


def test_published_solution_matches_its_task():
    sol = load_solution(EXAMPLE)
    task = load_task(EXAMPLE_TASK)
    assert sol.task_id == task.id
    assert set(sol.goal2time) == {g.id for g in task.goals}
    assert task.base.contains(sol.X_WB)
    steps = np.diff(sol.t)
    assert steps == pytest.approx(np.full(steps.shape, task.time_step), abs=1e-9)


def test_published_solution_round_trip(tmp_path: Path):
    sol = load_solution(EXAMPLE)
    out = tmp_path / "sol.json"
    write_solution(sol, out)
    again = load_solution(out)
    for name in ("t", "q", "dq", "ddq"):
        np.testing.assert_array_equal(getattr(again, name), getattr(sol, name))
    np.testing.assert_array_equal(again.X_WB.GetAsMatrix4(), sol.X_WB.GetAsMatrix4())
    assert solution_to_dict(again) == solution_to_dict(sol)
    written = json.loads(out.read_text())
    original = raw()
    assert list(written) == list(original)  # same keys in the same order
    assert list(written["trajectory"]) == list(original["trajectory"])
    assert written["trajectory"]["q"] == original["trajectory"]["q"]
    assert written["moduleConnection"] == original["moduleConnection"]


def test_new_solution_defaults_and_round_trip(tmp_path: Path):
    sol = small_solution()
    assert sol.author == ["drake_bpo"] and sol.tags == [] and sol.version == "2022"
    assert sol.date == datetime.date.today().isoformat()
    assert sol.cost_function == "cyc" and sol.computation_time == -1.0
    out = tmp_path / "deep" / "sol.json"
    write_solution(sol, out)
    data = json.loads(out.read_text())
    assert len(data["basePose"]) == 1 and len(data["basePose"][0]) == 4
    assert data["trajectory"]["goal2time"] == {"1": 0.02, "2": 0.04}
    again = load_solution(out)
    assert again.task_id == "simple/PTP_1"
    assert again.module_order == ("105", "2", "GEP2010IL")
    np.testing.assert_array_equal(again.q, sol.q)
    np.testing.assert_array_equal(again.dq, sol.dq)
    np.testing.assert_array_equal(again.X_WB.GetAsMatrix4(), sol.X_WB.GetAsMatrix4())
    assert again.goal2time == sol.goal2time and again.cost == sol.cost
    assert again.author == ["drake_bpo"] and again.email == [] and again.tags == []


# ------------------------------------------------------------------------------------------- bad input

Mutation = Callable[[dict], Any]


def _expect_error(path: Path, field: str, *words: str) -> SolutionError:
    with pytest.raises(SolutionError) as err:
        load_solution(path)
    msg = str(err.value)
    assert msg.startswith(f"{path}: "), msg
    assert err.value.field == field, msg
    for w in words:
        assert w in msg, msg
    return err.value


def _variant(tmp_path: Path, mutate: Mutation) -> Path:
    data = raw()
    mutate(data)
    path = tmp_path / "variant.json"
    path.write_text(json.dumps(data))
    return path


def test_missing_file(tmp_path: Path):
    _expect_error(tmp_path / "none.json", "", "does not exist")


def test_malformed_json(tmp_path: Path):
    path = tmp_path / "broken.json"
    path.write_text('{\n  "cost": 1.0,\n  "taskID" "x"\n}\n')
    _expect_error(path, "", "malformed JSON at line 3, column 12")


@pytest.mark.parametrize("literal", ["NaN", "Infinity", "-Infinity", "1e400"])
def test_non_finite_number(tmp_path: Path, literal: str):
    data = raw()
    data["trajectory"]["q"][5][2] = 12345.678
    path = tmp_path / "nan.json"
    path.write_text(json.dumps(data).replace("12345.678", literal))
    _expect_error(path, "trajectory.q[5][2]", "not finite")


def _set(keys: tuple, value: Any) -> Mutation:
    def mutate(d: dict) -> None:
        for k in keys[:-1]:
            d = d[k]
        d[keys[-1]] = value
    return mutate


def _del(keys: tuple) -> Mutation:
    def mutate(d: dict) -> None:
        for k in keys[:-1]:
            d = d[k]
        del d[keys[-1]]
    return mutate


def _ragged(d: dict) -> None:
    d["trajectory"]["dq"][7] = d["trajectory"]["dq"][7][:5]


def _not_increasing(d: dict) -> None:
    d["trajectory"]["t"][10] = d["trajectory"]["t"][9]


def _short_q(d: dict) -> None:
    d["trajectory"]["q"].pop()


NOT_RIGID = [[1, 0.1, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]
REFLECTION = [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, -1, 0], [0, 0, 0, 1]]

BAD_CASES: list[tuple[str, Mutation, str, tuple[str, ...]]] = [
    ("taskID missing", _del(("taskID",)), "taskID", ("required field is missing",)),
    ("taskID number", _set(("taskID",), 3), "taskID", ("expected a string, got number",)),
    ("version", _set(("version",), "2020b"), "version", ("unsupported solution version '2020b'",)),
    ("cost string", _set(("cost",), "9.7"), "cost", ("expected a number, got string",)),
    ("author string", _set(("author",), "me"), "author", ("expected an array, got string",)),
    ("moduleOrder empty", _set(("moduleOrder",), []), "moduleOrder", ("at least 1",)),
    ("moduleOrder float", _set(("moduleOrder", 2), 2.5), "moduleOrder[2]", ("string or an integer",)),
    ("moduleConnection length", _set(("moduleConnection", 3), [3, "24_c_out", 4]), "moduleConnection[3]",
     ("expected an array of 4 items, got 3",)),
    ("baseConnection item", _set(("baseConnection", 0, 2), None), "baseConnection[0][2]",
     ("string or an integer, got null",)),
    ("basePose missing", _del(("basePose",)), "basePose", ("required field is missing",)),
    ("basePose empty", _set(("basePose",), []), "basePose", ("at least 1",)),
    ("basePose bare matrix", _set(("basePose",), [[1, 0, 0, 0]] * 4), "basePose",
     ("got a single matrix; wrap it in a list",)),
    ("basePose item number", _set(("basePose",), [1.0]), "basePose[0]", ("expected an array, got number",)),
    ("basePose not rigid", _set(("basePose", 0), NOT_RIGID), "basePose[0]", ("not orthonormal",)),
    ("basePose reflection", _set(("basePose", 0), REFLECTION), "basePose[0]", ("determinant -1",)),
    ("basePose 3 rows", _set(("basePose", 0), NOT_RIGID[:3]), "basePose[0]", ("4 items, got 3",)),
    ("trajectory missing", _del(("trajectory",)), "trajectory", ("required field is missing",)),
    ("q missing", _del(("trajectory", "q")), "trajectory.q", ("required field is missing",)),
    ("ddq missing", _del(("trajectory", "ddq")), "trajectory.ddq", ("required field is missing",)),
    ("t not a list", _set(("trajectory", "t"), 0.0), "trajectory.t", ("expected an array, got number",)),
    ("t empty", _set(("trajectory", "t"), []), "trajectory.t", ("non-empty",)),
    ("t string entry", _set(("trajectory", "t", 3), "0.03"), "trajectory.t[3]", ("expected a number",)),
    ("t not increasing", _not_increasing, "trajectory.t[10]", ("strictly increasing",)),
    ("ragged dq", _ragged, "trajectory.dq[7]", ("expected 6 numbers", "got 5")),
    ("q row is a number", _set(("trajectory", "q", 4), 1.0), "trajectory.q[4]", ("expected an array",)),
    ("q shorter than t", _short_q, "trajectory.q", ("has 970 rows", "971 times")),
    ("q entry string", _set(("trajectory", "q", 0, 0), "0"), "trajectory.q[0][0]", ("expected a number",)),
    ("goal2time string", _set(("trajectory", "goal2time", "Goal 1"), "5.75"), "trajectory.goal2time.Goal 1",
     ("expected a number, got string",)),
    ("goal2time after the end", _set(("trajectory", "goal2time", "Goal 2"), 12.0),
     "trajectory.goal2time.Goal 2", ("outside the trajectory",)),
]


@pytest.mark.parametrize("mutate,field,words", [c[1:] for c in BAD_CASES], ids=[c[0] for c in BAD_CASES])
def test_bad_input_names_file_and_field(tmp_path: Path, mutate: Mutation, field: str, words: tuple[str, ...]):
    _expect_error(_variant(tmp_path, mutate), field, *words)


def test_dq_with_other_width_than_q(tmp_path: Path):
    def mutate(d: dict) -> None:
        d["trajectory"]["dq"] = [row[:5] for row in d["trajectory"]["dq"]]
    _expect_error(_variant(tmp_path, mutate), "trajectory.dq", "rows have 5 values", "have 6")


def test_several_base_poses_are_unsupported(tmp_path: Path):
    path = _variant(tmp_path, lambda d: d["basePose"].append(d["basePose"][0]))
    with pytest.raises(UnsupportedError, match=r"basePose: 2 base poses"):
        load_solution(path)


def test_write_rejects_an_invalid_solution(tmp_path: Path):
    q = small_solution().q.copy()
    q[2, 3] = np.nan
    out = tmp_path / "nan.json"
    with pytest.raises(SolutionError) as err:
        write_solution(small_solution(q=q), out)
    assert str(err.value).startswith(f"{out}: trajectory.q[2][3]: ")
    assert not out.exists()
    with pytest.raises(SolutionError, match=r"trajectory\.t\[3\]: times must be strictly increasing"):
        write_solution(small_solution(t=np.array([0.0, 0.01, 0.02, 0.02, 0.03])), out)
    with pytest.raises(SolutionError, match=r"trajectory\.ddq: has 4 rows"):
        write_solution(small_solution(ddq=np.zeros((4, 6))), out)
    with pytest.raises(SolutionError, match=r"trajectory\.goal2time\.2: time 1\.0 s lies outside"):
        write_solution(small_solution(goal2time={"2": 1.0}), out)
    with pytest.raises(SolutionError, match=r": cost: expected a finite number"):
        write_solution(small_solution(cost=float("inf")), out)
    assert not out.exists()
    assert list(tmp_path.iterdir()) == []  # no temporary files left behind either
