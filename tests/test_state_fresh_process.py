"""A saved FMU state restores into a fresh process (issue 15, item 7, review points 2, 5, 6).

The state check (``cueing.state_format.check_types``) compares a restored state with the
running instance and with what each library class *declares* (``STATE_DECLARATIONS``:
optional attributes, sentinels, shape rules, caches), not with what the process has seen:

* a state saved in this process restores, through its serialised bytes, into an instance
  in a **fresh process** (a subprocess that imported the FMU anew) set up with the same
  parameters and run elsewhere first (into the other phase: past a switch where the
  state was taken before one, or the reverse; the MPC then holds the plan and QP of the
  other horizon), and repeats the saved run's outputs bit for bit; every algorithm;
* crafted states with ``None`` where the class declares no optional attribute, with a key
  missing from a dictionary, or with an array of a shape its class does not declare are
  refused with fmi2Error and the reason logged (the FMU, in this process).

Bit-identical (``assert_array_equal``) as in tests/test_fmu_state.py: the state is the
slave's objects, a restored run repeats the same floating-point operations.
"""

from __future__ import annotations

import json
import pickle
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import test_fmu_state
from test_fmu_state import Slave, _cases, _join, _refused, _split

# the fixtures of tests/test_fmu_state.py (its instances, cases and input files)
slave = test_fmu_state.slave
cases = test_fmu_state.cases
noc_file = test_fmu_state.noc_file
telemetry_file = test_fmu_state.telemetry_file

ROOT = Path(__file__).resolve().parent.parent

#: case -> samples the fresh process's instance runs (same inputs) before the restore:
#: its phase then differs from the saved one's (switches of the cases: tests/test_fmu_state.py).
FRESH: dict[str, int] = {
    "cueing-classical": 120,
    # saved in the miscue phase at 0.35 s; the fresh instance has not switched yet
    "cueing-lqg-switched": 200,
    # saved in the onset before any switch (the switcher's "never" = -inf, plan of 10);
    # the fresh instance has passed the switch at 0.555 s (plan of 25, finite switch time)
    "cueing-mpc": 650,
    # saved in the miscue phase with leg limits active (plan of 25, QP of 25 cached); the
    # fresh instance is in the onset (plan of 10, no QP of 25)
    "cueing-mpc-limits": 150,
    "cueing-mpc6": 650,
    "cueing-noc": 120,
}


def _child(args: dict[str, Any]) -> int:
    """In the fresh process: the instance, its own run, the restore, the replayed window."""
    fmu = Path(args["fmu"])
    case = _cases(Path(args["noc_file"]), Path(args["telemetry_file"]))[args["case"]]
    s = Slave(fmu, "fresh")
    s.init(case.params if args["same_parameters"] else None)
    s.run(case.inputs, 0, args["fresh_steps"])
    state = s.fmu.deSerializeFMUstate(Path(args["blob"]).read_bytes())
    try:
        s.fmu.setFMUstate(state)
    except Exception as exc:
        reasons = [m for st, _c, m in s.log if st >= 3]
        print(json.dumps({"refused": str(exc), "log": reasons}))
        s.free()
        return 0
    np.save(args["out"], s.run(case.inputs, case.k0, case.k1))
    s.free()
    print(json.dumps({"restored": True}))
    return 0


def _fresh_process(tmp_path: Path, **args: Any) -> dict[str, Any]:
    args_file = tmp_path / "args.json"
    args_file.write_text(json.dumps(args))
    done = subprocess.run(
        [sys.executable, str(Path(__file__).resolve()), str(args_file)],
        capture_output=True,
        text=True,
        timeout=600,
        cwd=ROOT / "tests",
    )
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    return json.loads(done.stdout.strip().splitlines()[-1])


def _saved(slave, case) -> tuple[bytes, np.ndarray]:  # type: ignore[no-untyped-def]
    """The serialised state at ``case.k0`` and the outputs of the window after it."""
    a = slave(case.fmu, "a")
    a.init(case.params)
    a.run(case.inputs, 0, case.k0)
    state = a.fmu.getFMUstate()
    blob = bytes(a.fmu.serializeFMUstate(state))
    a.fmu.freeFMUstate(state)
    first = a.run(case.inputs, case.k0, case.k1)
    case.check(a, first)  # the window holds what the case is about (a switch, ...)
    return blob, first


@pytest.mark.parametrize("name", list(FRESH))
def test_a_state_restores_into_a_fresh_process_in_another_phase(
    slave, cases, fmus, noc_file, telemetry_file, tmp_path: Path, name: str
) -> None:
    case = cases[name]
    blob, first = _saved(slave, case)
    (tmp_path / "state.bin").write_bytes(blob)
    args = dict(
        fmu=str(fmus[case.fmu]), case=name, noc_file=str(noc_file),
        telemetry_file=str(telemetry_file), fresh_steps=FRESH[name],
        blob=str(tmp_path / "state.bin"), out=str(tmp_path / "out.npy"), same_parameters=True,
    )  # fmt: skip
    result = _fresh_process(tmp_path, **args)
    assert result == {"restored": True}, result
    np.testing.assert_array_equal(np.load(tmp_path / "out.npy"), first)


def test_a_state_of_another_algorithm_is_refused_in_a_fresh_process(
    slave, cases, fmus, noc_file, telemetry_file, tmp_path: Path
) -> None:
    """The MPC's state where a fresh process's instance runs the default (classical)
    algorithm (other parameters: every library object checked against its class's schema,
    which in that process has seen no MPC): refused with fmi2Error and the reason logged;
    nothing ran and the host process carries on."""
    case = cases["cueing-mpc"]
    blob, _ = _saved(slave, case)
    (tmp_path / "state.bin").write_bytes(blob)
    result = _fresh_process(
        tmp_path, fmu=str(fmus["Cueing"]), case="cueing-mpc", noc_file=str(noc_file),
        telemetry_file=str(telemetry_file), fresh_steps=10, blob=str(tmp_path / "state.bin"),
        out=str(tmp_path / "out.npy"), same_parameters=False,
    )  # fmt: skip
    assert "refused" in result, result
    reason = result["log"][-1]
    assert "state refused, nothing changed" in reason
    assert (
        "(SafeCueing.algorithm): holds a library object MPCCueing, expected a library "
        "object ClassicalWashout" in reason
    )


def test_crafted_none_missing_keys_and_shapes_are_refused(slave, cases) -> None:
    """``None`` where the class declares no optional attribute (a ``hexapod = None`` that
    would pass and fail at the next doStep), a dictionary with a key missing or added, an
    array of a shape its class does not declare: each fmi2Error with the reason logged,
    and the genuine state still restores bit for bit."""
    case = cases["cueing-mpc-limits"]
    a = slave("Cueing", "a")
    a.init(case.params)
    a.run(case.inputs, 0, case.k0)
    genuine = bytes(a.fmu.serializeFMUstate(a.fmu.getFMUstate()))
    reference = a.run(case.inputs, case.k0, case.k0 + 30)
    header, payload = _split(genuine)

    def crafted(edit: Any) -> str:
        state = pickle.loads(payload)  # the FMU's modules are this interpreter's (fmpy)
        edit(state)
        return _refused(a, _join(header, pickle.dumps(state, protocol=4)))

    reason = crafted(lambda s: setattr(s["chain"].layer, "hexapod", None))
    assert "chain.layer.hexapod: None where this FMU holds a library object Hexapod" in reason
    reason = crafted(lambda s: setattr(s["chain"].algorithm, "params", None))
    assert "chain.algorithm.params: None where" in reason
    reason = crafted(lambda s: s["chain"].algorithm.fallback_counts.pop("brake"))
    assert "chain.algorithm.fallback_counts: a dictionary with other keys" in reason
    assert "missing ['brake']" in reason
    reason = crafted(lambda s: s["chain"].algorithm.failure_counts.update(other=1))
    assert "extra ['other']" in reason
    plan = pickle.loads(payload)["chain"].algorithm._plan
    assert plan.shape == (25, 1)  # the miscue horizon's samples, the surge only
    reason = crafted(lambda s: setattr(s["chain"].algorithm, "_plan", np.zeros(25)))
    assert "chain.algorithm._plan: holds a array <f8 shape (25,)" in reason
    assert "expected a array <f8 shape (any, any) (the shape its class declares)" in reason

    def infinite_dwell(state: dict[str, Any]) -> None:  # a frozen dataclass, as crafted
        object.__setattr__(state["chain"].switcher.schedule, "min_dwell", float("inf"))

    reason = crafted(infinite_dwell)
    # the slave's own reference to the chain's switcher is compared first
    assert "switcher.schedule.min_dwell: inf, a non-finite number" in reason
    # declared: the plan of the onset horizon, the switcher's "never", an empty QP cache
    for edit in (
        lambda s: setattr(s["chain"].algorithm, "_plan", np.zeros((10, 1))),
        lambda s: setattr(s["chain"].switcher, "_since", -np.inf),
        lambda s: s["chain"].algorithm._qp_cache.clear(),
    ):
        state = pickle.loads(payload)
        edit(state)
        fmu_state = a.fmu.deSerializeFMUstate(_join(header, pickle.dumps(state, protocol=4)))
        a.fmu.setFMUstate(fmu_state)  # admitted
        a.fmu.freeFMUstate(fmu_state)
    a.fmu.setFMUstate(a.fmu.deSerializeFMUstate(genuine))
    np.testing.assert_array_equal(a.run(case.inputs, case.k0, case.k0 + 30), reference)


def test_a_crafted_qp_of_a_horizon_the_instance_does_not_hold_is_refused(slave, cases) -> None:
    """The MPC state saved in the miscue phase holds the QP of the miscue horizon (25); an
    instance still in the onset (horizon 10) does not hold one. A Hessian of another size
    in that QP (which DAQP would read with the size of the constraint matrix, out of
    bounds: tests/test_state_format.py::test_a_cached_qp_of_a_horizon_the_instance_does_
    not_hold_is_checked_in_full), other values, or a warm start of another length: each
    fmi2Error with the reason logged before any solve; the genuine state restores and
    repeats the saved run bit for bit."""
    case = cases["cueing-mpc-limits"]
    a = slave("Cueing", "a")
    a.init(case.params)
    a.run(case.inputs, 0, case.k0)
    genuine = bytes(a.fmu.serializeFMUstate(a.fmu.getFMUstate()))
    reference = a.run(case.inputs, case.k0, case.k0 + 30)
    header, payload = _split(genuine)
    key = (25, 25, "perception")
    b = slave("Cueing", "b")
    b.init(case.params)
    b.run(case.inputs, 0, FRESH["cueing-mpc-limits"])  # in the onset: no QP of 25

    def crafted(edit: Any) -> str:
        state = pickle.loads(payload)  # the FMU's modules are this interpreter's (fmpy)
        qp = state["chain"].algorithm._qp_cache[key]
        edit(qp)
        return _refused(b, _join(header, pickle.dumps(state, protocol=4)))

    nvar = pickle.loads(payload)["chain"].algorithm._qp_cache[key].nvar
    where = "chain.algorithm: _qp_cache[(25, 25, 'perception')]: "
    reason = crafted(lambda qp: setattr(qp, "hessian", qp.hessian[:1, :1].copy()))
    assert where + f"hessian / g_r not of shapes {(nvar, nvar)}" in reason
    reason = crafted(lambda qp: setattr(qp, "hessian", 2.0 * qp.hessian))
    assert where + "hessian: other values than this FMU's QP of these horizons" in reason
    reason = crafted(lambda qp: setattr(qp, "sense", np.zeros(4, np.intc)))
    assert where + "sense (DAQP warm start)" in reason
    state = b.fmu.deSerializeFMUstate(genuine)
    b.fmu.setFMUstate(state)
    b.fmu.freeFMUstate(state)
    np.testing.assert_array_equal(b.run(case.inputs, case.k0, case.k0 + 30), reference)


if __name__ == "__main__":  # the fresh process of the tests above
    sys.exit(_child(json.loads(Path(sys.argv[1]).read_text())))
