"""Saved FMU state is data (issue 15, item 7): cueing.state_format reads a state without
running code named by it. Library level (no FMU); the FMU level, with the header and the
fmi2Error status, is tests/test_fmu_state.py::test_crafted_states_are_refused_and_run_nothing.

Each crafted blob is written opcode by opcode (pickletools' names), as an attacker would,
so that the test does not depend on what the pickler happens to emit."""

from __future__ import annotations

import dataclasses
import os
import pickle
import struct
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from cueing import state_format as sf
from cueing.algorithms import make_algorithm
from cueing.hexapod import default_hexapod
from cueing.noc import NOCReplay
from cueing.phases import PhaseSwitcher
from cueing.safety import SafeCueing, SafetyLayer

DT = 1e-3


def _chain(name: str) -> SafeCueing:
    alg = make_algorithm(name, DT, {}, hexapod=default_hexapod())
    chain = SafeCueing(alg, SafetyLayer(default_hexapod(), DT, initial_pose=alg.initial_pose))
    for k in range(60):
        chain.step(np.array([3.0 * np.sin(0.01 * k), 0.5, 9.81]), np.array([0.0, 0.0, 0.1]))
    return chain


def _u(s: str) -> bytes:  # SHORT_BINUNICODE
    b = s.encode()
    return b"\x8c" + bytes([len(b)]) + b


def _global(module: str, name: str) -> bytes:  # STACK_GLOBAL
    return _u(module) + _u(name) + b"\x93"


def _blob(body: bytes) -> bytes:
    return b"\x80\x04" + body + b"."  # PROTO 4 ... STOP


def _refused(blob: bytes) -> str:
    with pytest.raises(sf.StateError) as err:
        sf.load_state(blob)
    return str(err.value)


@pytest.mark.parametrize("name", ["classical", "lqg", "mpc"])
def test_a_state_reads_back_bit_identical(name: str) -> None:
    chain = _chain(name)
    state = {"chain": chain, "t": 0.06, "buf": np.arange(6.0)}
    restored = sf.load_state(sf.dump_state(state))
    sf.check_types(restored, state, sf.schema_of(state))
    assert restored["buf"].flags.writeable  # the slave updates arrays in place
    for k in range(40):
        f, w = np.array([-4.0, 1.0, 9.81]), np.array([0.0, 0.02 * k, 0.0])
        a, b = chain.step(f, w), restored["chain"].step(f, w)
        np.testing.assert_array_equal(a.pose, b.pose)
        np.testing.assert_array_equal(a.acceleration, b.acceleration)


def test_a_payload_is_refused_and_does_not_run(tmp_path: Path) -> None:
    marker = tmp_path / "ran"
    evil = _blob(_global("posix", "system") + _u(f"touch {marker}") + b"\x85R")  # TUPLE1 REDUCE
    assert "posix.system, which is not a type of this FMU" in _refused(evil)
    assert not marker.exists()
    for module, name in [
        ("builtins", "eval"),
        ("copyreg", "_reconstructor"),
        ("builtins", "bytearray"),
        ("numpy", "zeros"),
        ("cueing.vehicle", "braking_manoeuvre"),
        ("builtins", "getattr"),
    ]:
        reason = _refused(_blob(_global(module, name) + b")R"))  # EMPTY_TUPLE REDUCE
        assert f"{module}.{name}, which is not a type" in reason


def test_no_constructor_of_a_library_class_runs(tmp_path: Path) -> None:
    """REDUCE on one of our classes would call its constructor (NOCReplay.__init__ opens
    a file): refused; NEWOBJ with arguments (``cls.__new__(cls, *args)``) too."""
    target = tmp_path / "opened.npz"
    target.write_bytes(b"not a trajectory")
    reduce = _global("cueing.noc", "NOCReplay") + _u(str(target)) + b"G?PbM\xd2\xf1\xa9\xfc\x86R"
    reason = _refused(_blob(reduce))  # NOCReplay(path, 1e-3)
    assert "call of NOCReplay" in reason and "never constructed" in reason
    newobj = _global("cueing.noc", "NOCReplay") + _u(str(target)) + b"\x85\x81"  # NEWOBJ
    assert "new NOCReplay with arguments" in _refused(_blob(newobj))
    # the module-level object of NOCReplay was never made, and the file is as it was
    assert target.read_bytes() == b"not a trajectory"
    # __new__ without arguments then a dictionary: the legitimate form, no __init__
    ok = sf.load_state(_blob(_global("cueing.noc", "NOCReplay") + b")\x81}" + _u("x") + b"K\x01sb"))
    assert type(ok) is NOCReplay and vars(ok) == {"x": 1}


def test_memory_exhaustion_is_refused_fast() -> None:
    """``bytearray(10**12)`` from a 40-byte blob is refused before it allocates; the
    BYTEARRAY8 opcode, out-of-band buffers and a blob over MAX_STATE_BYTES too."""
    t0 = time.perf_counter()
    n = b"\x8a\x06" + (10**12).to_bytes(6, "little")  # LONG1
    huge = _global("builtins", "bytearray") + n + b"\x85R"
    assert "bytearray" in _refused(_blob(huge))
    assert "can run code" in _refused(_blob(b"\x96" + struct.pack("<Q", 10**12)))  # BYTEARRAY8
    assert "can run code" in _refused(_blob(b"\x97"))  # NEXT_BUFFER
    assert "more than" in _refused(b"\x80\x04" + b"N" * (sf.MAX_STATE_BYTES + 1))
    assert time.perf_counter() - t0 < 5.0


@pytest.mark.parametrize(
    ("body", "reason"),
    [
        (b"(" + _u("os") + _u("system") + b"i", "can run code"),  # INST
        (b"\x82\x01", "can run code"),  # EXT1
        (b"\x8c\x01xQ", "can run code"),  # BINPERSID
        # APPEND / SETITEM onto a library object would call its methods
        (_global("cueing.noc", "NOCReplay") + b")\x81" + b"K\x01a", "append to a NOCReplay"),
        (_global("cueing.noc", "NOCReplay") + b")\x81" + b"K\x01K\x02s", "item assignment"),
        # an object array (any object inside an array)
        (
            _global("numpy._core.multiarray", "_reconstruct")
            + _global("numpy", "ndarray")
            + b"K\x00\x85C\x01b\x87R"
            + b"K\x01K\x01\x85"
            + _global("numpy", "dtype")
            + _u("O8")
            + b"\x89\x88\x87R"
            + b"\x89]\x8c\x01x\x85\x8c\x01yatb",
            "numpy dtype 'O8'",
        ),
        # a dictionary key whose hash would run code of an object
        (b"}" + _global("cueing.noc", "NOCReplay") + b")\x81K\x01s", "dictionary key of type"),
        # BUILD into something else than our objects or numpy's
        (b"]}b", "state for a list"),
    ],
    ids=["inst", "ext", "persid", "append", "setitem", "object-array", "key", "build-list"],
)
def test_opcodes_that_call_code_are_refused(body: bytes, reason: str) -> None:
    if b"numpy._core" in body and not hasattr(np, "_core"):
        body = body.replace(b"\x16numpy._core.multiarray", b"\x15numpy.core.multiarray")
    assert reason in _refused(_blob(body))


def test_truncated_and_garbage_data_are_refused() -> None:
    blob = sf.dump_state({"chain": _chain("classical")})
    assert "unreadable data" in _refused(blob[: len(blob) // 2])
    assert "unreadable data" in _refused(os.urandom(64))


def _check_refused(restored: Any, current: Any, schema: sf.Schema) -> str:
    with pytest.raises(sf.StateError) as err:
        sf.check_types(restored, current, schema)
    return str(err.value)


def test_attribute_kinds_are_checked_against_the_running_instance() -> None:
    chain = _chain("classical")
    state = {"chain": chain}
    schema = sf.schema_of(state)

    def bad(edit: Any) -> str:
        restored = sf.load_state(sf.dump_state(state))
        edit(restored["chain"])
        return _check_refused(restored, state, schema)

    assert "chain.layer.dt: holds a str, expected a number" in bad(
        lambda c: setattr(c.layer, "dt", "0.001")
    )
    assert "chain.layer: holds a list, expected a library object SafetyLayer" in bad(
        lambda c: setattr(c, "layer", [1.0])
    )
    # a float that is finite in the running instance stays finite
    assert "chain.layer.dt: inf, a non-finite number" in bad(
        lambda c: setattr(c.layer, "dt", float("inf"))
    )
    # None where a value was (an unset optional attribute) is admitted
    restored = sf.load_state(sf.dump_state(state))
    restored["chain"].switcher = None
    sf.check_types(restored, state, schema)
    assert pickle.loads(sf.dump_state(1.5)) == 1.5  # plain pickle reads it too


def test_array_shapes_and_dtypes_are_those_of_the_running_instance() -> None:
    chain = _chain("lqg")
    state = {"chain": chain}
    schema = sf.schema_of(state)
    name, value = next(
        (k, v) for k, v in vars(chain.algorithm).items() if isinstance(v, np.ndarray) and v.size
    )
    where = f"chain.algorithm.{name}"
    for wrong, found in [
        (np.zeros(value.size + 1), f"array <f8 shape ({value.size + 1},)"),
        (value.astype(np.float32), f"array <f4 shape {value.shape}"),
        (value.reshape(1, -1), f"array <f8 shape (1, {value.size})"),
    ]:
        restored = sf.load_state(sf.dump_state(state))
        setattr(restored["chain"].algorithm, name, wrong)
        reason = _check_refused(restored, state, schema)
        assert f"{where}: holds a {found}, expected a array <f8 shape {value.shape}" in reason


def test_attribute_sets_are_those_of_the_running_instance() -> None:
    """An extra attribute (which a method may later read instead of its class's default)
    or a missing one is refused, on the instance's own objects and, by the schema, on
    objects of another class."""
    chain = _chain("classical")
    state = {"chain": chain}
    schema = sf.schema_of(state)
    restored = sf.load_state(sf.dump_state(state))
    restored["chain"].layer.extra = 1.0
    assert "extra ['extra']" in _check_refused(restored, state, schema)
    restored = sf.load_state(sf.dump_state(state))
    del restored["chain"].layer.dt
    assert "missing ['dt']" in _check_refused(restored, state, schema)

    # another algorithm's state where this one's runs: checked by the schema of its class
    lqg = {"chain": _chain("lqg")}
    sf.schema_of(lqg, schema)
    restored = sf.load_state(sf.dump_state(lqg))
    sf.check_types(restored, state, schema)  # another run's state: admitted
    restored["chain"].algorithm.extra = 1.0
    reason = _check_refused(restored, state, schema)
    assert "a LQGCueing with other attributes" in reason and "extra ['extra']" in reason


def test_an_object_of_a_class_the_schema_has_not_seen_is_refused() -> None:
    """A state of the LQG where the running instance holds a classical washout and this
    process never saved an LQG: nothing to check its objects against, refused."""
    state = {"chain": _chain("classical")}
    restored = sf.load_state(sf.dump_state({"chain": _chain("lqg")}))
    reason = _check_refused(restored, state, sf.schema_of(state))
    assert "chain.algorithm: holds a LQGCueing, which this FMU instance neither holds" in reason
    # hidden where the running instance holds None, or in a list of another length
    noc_state = {"x": None, "y": [1.0]}
    for key in ("x", "y"):
        value = sf.load_state(sf.dump_state(_chain("classical")))
        restored = {**noc_state, key: value if key == "x" else [1.0, value]}
        reason = _check_refused(restored, noc_state, {})
        assert "holds a SafeCueing, which this FMU instance neither holds" in reason


@pytest.mark.parametrize(
    ("value", "name"),
    [
        (_global("cueing.safety", "SafetyLayer"), "cueing.safety.SafetyLayer"),
        (_global("numpy", "ndarray"), "numpy.ndarray"),
        (
            _global("cueing.state_format", "_rebuild_state_space"),
            "cueing.state_format._rebuild_state_space",
        ),
        (_global("builtins", "set"), "builtins.set"),
    ],
    ids=["library-class", "numpy-type", "rebuild-function", "builtin"],
)
def test_a_class_or_function_as_a_value_is_refused(value: bytes, name: str) -> None:
    """The unpickler hands out classes and functions to build data; one kept as a value
    (an attribute holding SafetyLayer would make the slave call it) is refused."""
    obj = _global("cueing.noc", "NOCReplay") + b")\x81}" + _u("source") + value + b"sb"
    assert f"value {name} (a class or function, not data)" in _refused(_blob(obj))
    assert f"value {name}" in _refused(_blob(b"]" + value + b"a"))  # in a list


def test_a_state_space_gets_only_its_own_attributes() -> None:
    import control

    system = control.ss([[-1.0]], [[1.0]], [[1.0]], [[0.0]])
    system.extra = 1.0
    assert "StateSpace attribute(s) ['extra']" in _refused(sf.dump_state(system))
    clean = control.ss([[-1.0]], [[1.0]], [[1.0]], [[0.0]])
    back = sf.load_state(sf.dump_state(clean))
    np.testing.assert_array_equal(back.A, clean.A)
    assert callable(back.updfcn)  # made by its constructor, not read


def test_a_six_dof_mpc_with_the_lap_preview_reads_back_bit_identical() -> None:
    """The coupled MPC with ``preview = "lap"`` holds its LapPreview (and its track and
    car) in the state: admitted, and the restored copy repeats the same solves."""
    from cueing.algorithms.mpc import MPCCueing, MPCParameters

    params = MPCParameters(freedoms="all", preview="lap", preview_car="f1_2024")
    alg = MPCCueing(DT, params)
    chain = SafeCueing(alg, SafetyLayer(default_hexapod(), DT, initial_pose=alg.initial_pose))
    f, w = np.array([-8.0, 2.0, 9.81]), np.zeros(3)
    for k in range(30):
        alg.set_lap_distance(10.0 + k)
        chain.step(f, w)
    state = {"chain": chain}
    restored = sf.load_state(sf.dump_state(state))
    sf.check_types(restored, state, sf.schema_of(state))
    for k in range(20):
        for c in (chain, restored["chain"]):
            c.algorithm.set_lap_distance(40.0 + k)
        a, b = chain.step(f, w), restored["chain"].step(f, w)
        np.testing.assert_array_equal(a.pose, b.pose)
        np.testing.assert_array_equal(a.acceleration, b.acceleration)


def test_a_key_of_shared_tuples_is_refused_quickly() -> None:
    """DUP + TUPLE2 repeated builds a tuple DAG whose walk (and hash) doubles per pair of
    opcodes: 47 bytes took 6.5 s before the key budget; now it is refused at once."""
    body = b"}" + b"K\x01" + b"2\x86" * 40 + b"K\x00s"  # {DAG: 0}: DUP, TUPLE2 x 40
    t0 = time.process_time()
    assert "key" in _refused(_blob(body))
    assert time.process_time() - t0 < 1.0


def test_build_on_an_enum_member_is_refused_and_changes_nothing() -> None:
    """An enum member is a process-wide singleton: a BUILD on it is refused, and the member
    is the same afterwards (a 60-byte blob made Phase.ONSET print as MISCUE)."""
    from cueing.algorithms.base import Phase

    before = dict(vars(Phase.ONSET))
    member = _global("cueing.algorithms.base", "Phase") + b"K" + bytes([int(Phase.ONSET)])
    member += b"\x85R"  # TUPLE1, REDUCE: the member by value
    body = member + b"}" + _u("_name_") + _u("MISCUE") + b"sb"  # {..}: SETITEM, BUILD
    assert "enum" in _refused(_blob(body))
    assert dict(vars(Phase.ONSET)) == before and Phase.ONSET.name == "ONSET"


def test_a_state_of_another_setup_is_checked_by_the_class_schema() -> None:
    """Parameters set sizes (a manoeuvre's length): a state saved with other parameters
    than the running instance's has its library objects checked against the schema of
    their class (shapes the process has seen), not against the instance's shapes."""
    from cueing.vehicle import BrakingManoeuvre, braking_manoeuvre

    def motion(cruise: float) -> dict[str, Any]:
        return {"motion": braking_manoeuvre(BrakingManoeuvre(cruise_time=cruise), dt=DT)}

    state, other = motion(0.1), motion(0.5)
    n, n_other = state["motion"].time.size, other["motion"].time.size
    schema = sf.schema_of(state)
    restored = sf.load_state(sf.dump_state(other))
    assert (
        f"motion.time: holds a array <f8 shape ({n_other},), expected a array <f8 shape "
        f"({n},)" in _check_refused(restored, state, schema)
    )  # the same setup: exact shapes
    with pytest.raises(sf.StateError, match=r"VehicleMotion\.time\): holds a array <f8 shape"):
        sf.check_types(restored, state, schema, same_setup=False)  # a shape never seen
    sf.schema_of(other, schema)  # this process saved a state of that setup
    sf.check_types(restored, state, schema, same_setup=False)


def _switcher_state(since: float, dt: float) -> dict[str, Any]:
    from cueing.phases import PhaseSchedule, PhaseSwitcher

    x = PhaseSwitcher(PhaseSchedule(rule="time", switch_times=(0.5,)), default_hexapod())
    x._since = since
    x.schedule = dataclasses.replace(x.schedule)
    object.__setattr__(x.schedule, "min_dwell", dt)  # as a crafted state could hold it
    return {"x": x}


def test_an_infinity_is_admitted_only_where_its_class_declares_a_sentinel() -> None:
    """The phase switcher's "never" time (-inf until the first switch) may come back where
    the running instance's is finite (it has switched), with a schema of the running
    instance alone (a fresh process: nothing learned); an infinity in another attribute
    may not, and NaN nowhere."""
    assert "_since" in sf.declared(PhaseSwitcher).sentinel
    state = _switcher_state(1.5, 1e-3)
    schema = sf.schema_of(state)  # what a fresh process knows: the running instance
    sf.check_types(sf.load_state(sf.dump_state(_switcher_state(-np.inf, 1e-3))), state, schema)
    reason = _check_refused(sf.load_state(sf.dump_state(_switcher_state(1.5, np.inf))), state,
                            schema)  # fmt: skip
    assert "x.schedule.min_dwell: inf, a non-finite number where this FMU's is finite" in reason
    # the same where the running instance holds no switcher (checked by schema and
    # declaration): -inf admitted in the sentinel, refused in min_dwell
    empty = {"x": None}
    sf.check_types(sf.load_state(sf.dump_state(_switcher_state(-np.inf, 1e-3))), empty, schema)
    reason = _check_refused(sf.load_state(sf.dump_state(_switcher_state(1.5, -np.inf))), empty,
                            schema)  # fmt: skip
    assert "(PhaseSchedule.min_dwell): -inf, a non-finite number" in reason


def test_none_is_admitted_only_where_its_class_declares_it() -> None:
    """``None`` where the running instance holds a value: refused (``layer.hexapod =
    None`` would pass the check and fail at the next step), unless the class declares the
    attribute optional (the LQG's pending phase switch), both where the running instance
    has an object to compare with and where it has not (checked by the schema)."""
    chain = _chain("lqg")
    state = {"chain": chain}
    schema = sf.schema_of(state)
    restored = sf.load_state(sf.dump_state(state))
    restored["chain"].layer.hexapod = None
    reason = _check_refused(restored, state, schema)
    assert "chain.layer.hexapod: None where this FMU holds a library object Hexapod" in reason
    assert "declares optional" in reason
    restored = sf.load_state(sf.dump_state(state))
    restored["chain"].algorithm.params = None
    assert "chain.algorithm.params: None where" in _check_refused(restored, state, schema)
    # declared optional: admitted
    assert "_pending" in sf.declared(type(chain.algorithm)).optional
    restored = sf.load_state(sf.dump_state(state))
    restored["chain"].algorithm._pending = None
    sf.check_types(restored, state, schema)
    # where the running instance holds another algorithm: the schema and the declaration
    classical = {"chain": _chain("classical")}
    restored = sf.load_state(sf.dump_state(state))
    restored["chain"].algorithm.params = None
    reason = _check_refused(restored, classical, schema)
    assert "(LQGCueing.params): None, where this FMU's class holds a value" in reason
    restored = sf.load_state(sf.dump_state(state))
    sf.check_types(restored, classical, schema)  # the genuine one: admitted


def test_a_dictionary_has_the_running_instance_keys() -> None:
    """A key missing from (or added to) a restored dictionary is refused; a cache declared
    of variable keys (the MPC's QPs by horizon) may hold other keys."""
    chain = _chain("mpc")
    state = {"chain": chain}
    schema = sf.schema_of(state)
    restored = sf.load_state(sf.dump_state(state))
    del restored["chain"].algorithm.fallback_counts["brake"]
    reason = _check_refused(restored, state, schema)
    assert "chain.algorithm.fallback_counts: a dictionary with other keys than this FMU's" in (
        reason
    )
    assert "missing ['brake'], extra []" in reason
    restored = sf.load_state(sf.dump_state(state))
    restored["chain"].algorithm.fallback_counts["other"] = 0
    assert "extra ['other']" in _check_refused(restored, state, schema)
    # the top level too (the slave's attribute table)
    restored = sf.load_state(sf.dump_state({"chain": chain, "t": 0.0}))
    del restored["t"]
    assert "missing ['t']" in _check_refused(restored, {"chain": chain, "t": 0.0}, schema)
    # a declared cache: another key set admitted (an empty cache is rebuilt on demand)
    assert "_qp_cache" in sf.declared(type(chain.algorithm)).variable_keys
    restored = sf.load_state(sf.dump_state(state))
    restored["chain"].algorithm._qp_cache.clear()
    sf.check_types(restored, state, schema)


def _mpc_chain(k_end: int, freedoms: str = "surge") -> SafeCueing:
    """The MPC with the onset horizon 10 and the miscue horizon 25, switched to the miscue
    phase at 0.04 s and back at 0.2 s (from a braking cue); it solves every 10 ms, so its
    plan has 25 samples from 0.08 s to 0.24 s."""
    from cueing.phases import PhaseSchedule, PhaseSwitcher

    tuning = {"n_prediction": 10, "n_control": 10, "n_prediction_miscue": 25,
              "n_control_miscue": 25, "freedoms": freedoms}  # fmt: skip
    hx = default_hexapod()
    alg = make_algorithm("mpc", DT, tuning, hexapod=hx)
    switcher = PhaseSwitcher(PhaseSchedule(rule="time", switch_times=(0.04, 0.2)), hx)
    chain = SafeCueing(alg, SafetyLayer(hx, DT, initial_pose=alg.initial_pose), switcher=switcher)
    for k in range(k_end):
        chain.step(np.array([-6.0, 0.0, 9.81]), np.zeros(3), k * DT)
    return chain


@pytest.mark.parametrize("freedoms", ["surge", "all"])
def test_the_plan_of_either_horizon_restores_into_a_fresh_process(freedoms: str) -> None:
    """The MPC's plan has the onset (10) or the miscue (25) horizon's length: a state taken
    in one phase restores into an instance in the other, with a schema of that instance
    alone (a fresh process: nothing learned from the saved run), and repeats the same
    solves; a plan of a shape the class does not declare is refused."""
    saved = _mpc_chain(120, freedoms)  # in the miscue phase: plan of 25
    running = _mpc_chain(20, freedoms)  # in the onset phase, no switch yet: plan of 10
    assert saved.algorithm._plan.shape[0] == 25 and running.algorithm._plan.shape[0] == 10
    assert saved.switcher._since > 0 and running.switcher._since == -np.inf
    for a, b in ((saved, running), (running, saved)):
        state = {"chain": b}
        restored = sf.load_state(sf.dump_state({"chain": a}))
        sf.check_types(restored, state, sf.schema_of(state))
        for k in range(120, 260):  # through the switch back to onset
            f, w = np.array([-6.0, 0.0, 9.81]), np.zeros(3)
            x = restored["chain"].step(f, w, k * DT)
            y = a.step(f, w, k * DT)
            np.testing.assert_array_equal(x.pose, y.pose)
            np.testing.assert_array_equal(x.acceleration, y.acceleration)
        a, b = _mpc_chain(120, freedoms), _mpc_chain(20, freedoms)  # as they were
    state = {"chain": running}
    restored = sf.load_state(sf.dump_state(state))
    plan = restored["chain"].algorithm._plan
    restored["chain"].algorithm._plan = plan[:, 0]  # one dimension less
    reason = _check_refused(restored, state, sf.schema_of(state))
    assert "chain.algorithm._plan: holds a array <f8 shape" in reason
    assert "(the shape its class declares)" in reason


def test_the_declarations_cover_what_runs_hold() -> None:
    """Every attribute of a library object that is None, infinite, of a changing shape or
    of a changing key set in runs of every algorithm with phase switches (the states
    taken, as written and read back) is declared so (:data:`sf.STATE_DECLARATIONS`), and
    every class of :data:`sf.STATE_TYPES` but the enums has a declaration."""
    import collections
    import enum
    import importlib

    from cueing.phases import PhaseSchedule, PhaseSwitcher

    for module, name in sf.STATE_TYPES:
        cls = getattr(importlib.import_module(f"cueing.{module}"), name)
        assert issubclass(cls, enum.Enum) or (module, name) in sf.STATE_DECLARATIONS, name
    undeclared: set[str] = set()
    seen: dict[tuple[int, str], set[Any]] = collections.defaultdict(set)
    classes = sf.library_classes()

    def scan(root: Any, track: bool = True) -> None:
        """``track``: follow shapes and key sets (objects of one run: their ids stay)."""
        for x in sf._objects(root):
            if type(x) not in classes or isinstance(x, enum.Enum):
                continue
            decl, cls = sf.declared(type(x)), type(x).__qualname__
            for k, v in vars(x).items():
                if v is None and k not in decl.optional:
                    undeclared.add(f"{cls}.{k}: None")
                if isinstance(v, float) and np.isinf(v) and k not in decl.sentinel:
                    undeclared.add(f"{cls}.{k}: infinite")
                if isinstance(v, np.ndarray) and track:
                    seen[(id(x), k)].add(v.shape)
                    if len(seen[(id(x), k)]) > 1 and k not in decl.shapes:
                        undeclared.add(f"{cls}.{k}: shapes {seen[(id(x), k)]}")
                if isinstance(v, dict) and track:
                    seen[(id(x), k)].add(frozenset(map(repr, v)))
                    if len(seen[(id(x), k)]) > 1 and k not in decl.variable_keys:
                        undeclared.add(f"{cls}.{k}: keys")

    mpc = {"n_prediction": 10, "n_control": 10, "n_prediction_miscue": 25,
           "n_control_miscue": 25}  # fmt: skip
    from cueing.algorithms.lqg import LAP_TUNING

    for name, tuning in [
        ("classical", {}),
        ("lqg", {"strategy": "switched"}),
        ("lqg", {**LAP_TUNING, "strategy": "switched"}),
        ("mpc", mpc),
        ("mpc", {**mpc, "freedoms": "all"}),
    ]:
        hx = default_hexapod()
        alg = make_algorithm(name, DT, tuning, hexapod=hx)
        rule = "none" if name == "classical" else "time"
        switcher = PhaseSwitcher(PhaseSchedule(rule=rule, switch_times=(0.06, 0.12)), hx)
        chain = SafeCueing(alg, SafetyLayer(hx, DT, initial_pose=alg.initial_pose),
                           switcher=switcher)  # fmt: skip
        seen.clear()  # ids of another run's objects may come again
        scan(chain)
        for k in range(180):
            f = np.array([-8.0 if k < 100 else 0.0, 1.0, 9.81])
            chain.step(f, np.array([0.0, 0.0, 0.1]), k * DT)
            if k % 10 == 0:
                scan(chain)
                scan(sf.load_state(sf.dump_state(chain)), track=False)  # what a state holds
    assert not undeclared, sorted(undeclared)


class _StoppedError(Exception):
    """Raised by the stand-in for DAQP's ``Model.setup``: the real call is never made."""


def test_a_cached_qp_of_a_horizon_the_instance_does_not_hold_is_checked_in_full(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """A saved MPC state in the miscue phase holds the QP of the miscue horizon (25), which
    an instance still in the onset (horizon 10) does not hold: that QP is checked against
    the one the instance builds for those horizons (``MPCCueing.check_restored``): every
    array's shape, dtype, layout and values, the integer row indices, the horizons, the
    DAQP warm start; a key that is no phase's horizon is refused. Without that check (the
    class's declared ``check`` off) a Hessian of another size passes the structural check
    (a QP's sizes are free: dtype and number of dimensions) and reaches DAQP's
    ``Model.setup`` (as ``daqp.solve``), which takes the number of variables from the
    constraint matrix and reads ``n * n`` values of the Hessian with no size check
    (daqp.pyx: ``H_ptr = &H[0, 0]``): 49 values from an array of 1, out of bounds (a
    stand-in records the call and stops it)."""
    from cueing.algorithms.mpc import coupled

    saved, running = _mpc_chain(120), _mpc_chain(20)
    key = (25, 25, "perception")
    assert key in saved.algorithm._qp_cache and key not in running.algorithm._qp_cache
    state = {"chain": running}
    schema = sf.schema_of(state)
    nvar = saved.algorithm._qp_cache[key].nvar
    n_rows = saved.algorithm._qp_cache[key].n_rows
    assert nvar == 7  # 25 samples in blocks of 4, the surge

    def crafted(edit: Any) -> Any:
        restored = sf.load_state(sf.dump_state({"chain": saved}))
        edit(restored["chain"].algorithm._qp_cache[key])
        return restored

    def truncated(name: str, rows: int = 1) -> Any:
        return lambda qp: setattr(qp, name, getattr(qp, name)[:rows].copy())

    sf.check_types(crafted(lambda qp: None), state, schema)  # the genuine one: admitted
    where = "chain.algorithm: _qp_cache[(25, 25, 'perception')]: "
    cases: list[tuple[Any, str]] = [
        (lambda qp: setattr(qp, "hessian", qp.hessian[:1, :1].copy()), "hessian / g_r not of"),
        (truncated("g_x"), "g_x: shape (1, 17), expected (7, 17)"),
        (truncated("phi_qv", 5), "phi_qv: shape (5, 17), expected (50, 17)"),
        (truncated("stroke_k", 3), "stroke_k: shape (3,), expected (25,)"),
        (lambda qp: qp.acc_k.__setitem__(0, 10**6), "acc_k: other values than"),
        (lambda qp: setattr(qp, "hessian", -qp.hessian), "hessian: other values than"),
        (lambda qp: setattr(qp, "n_rows", qp.n_rows + 1), f"n_rows: {n_rows + 1}, expected"),
        (lambda qp: setattr(qp, "sense", np.zeros(3, np.intc)), "sense (DAQP warm start)"),
        (lambda qp: setattr(qp, "sense", np.full(n_rows, 16, np.intc)), "sense (DAQP warm"),
    ]
    for edit, reason in cases:
        found = _check_refused(crafted(edit), state, schema)
        assert found.startswith(where) and reason in found, found
    # a float warm start: refused by the structure check already (dtype)
    found = _check_refused(
        crafted(lambda qp: setattr(qp, "sense", np.zeros(n_rows))), state, schema
    )
    assert "(_CoupledQP.sense): holds a array <f8 ndim 1, expected a array <i4" in found
    # the Hessian's values in Fortran order (DAQP reads it as C order)
    found = _check_refused(
        crafted(lambda qp: setattr(qp, "hessian", np.asfortranarray(qp.hessian))), state, schema
    )
    assert "hessian: not C-contiguous" in found, found
    # a warm start that DAQP wrote is admitted (flags 0, 1, 3)
    flags = np.zeros(n_rows, np.intc)
    flags[:2] = (1, 3)
    sf.check_types(crafted(lambda qp: setattr(qp, "sense", flags)), state, schema)
    # a QP of horizons that are no phase's
    restored = sf.load_state(sf.dump_state({"chain": saved}))
    cache = restored["chain"].algorithm._qp_cache
    cache[(50, 50, "perception")] = cache.pop(key)
    assert "a QP of (50, 50, 'perception'), not a phase's" in _check_refused(
        restored, state, schema
    )
    # the horizons in use no phase's (the next solve would build their QP)
    restored = sf.load_state(sf.dump_state({"chain": saved}))
    restored["chain"].algorithm.n_prediction = 10**6
    assert "horizons and cost in use (1000000, 25, 'perception')" in _check_refused(
        restored, state, schema
    )
    # the preview times and the reference maps of the horizon
    restored = sf.load_state(sf.dump_state({"chain": saved}))
    restored["chain"].algorithm._taus[25] = restored["chain"].algorithm._taus[25][:3].copy()
    assert "_taus[25]: not the preview times" in _check_refused(restored, state, schema)

    # Without the check: admitted, and the crafted Hessian reaches the solver.
    decl_key = ("algorithms.mpc.coupled", "MPCCueing")
    off = dataclasses.replace(sf.STATE_DECLARATIONS[decl_key], check="")
    monkeypatch.setitem(sf.STATE_DECLARATIONS, decl_key, off)
    restored = crafted(lambda qp: setattr(qp, "hessian", qp.hessian[:1, :1].copy()))
    sf.check_types(restored, state, schema)  # admitted: sizes are free, dtype and ndim match
    calls: list[tuple[tuple[int, ...], ...]] = []

    class StandIn:
        """In place of this thread's DAQP workspace (``coupled._daqp_model``): records the
        arrays ``setup`` is given and stops the step before DAQP reads them."""

        def __init__(self) -> None:
            self.settings: dict[str, Any] = {}

        def setup(self, h: Any, f: Any, a: Any, *args: Any, **kwargs: Any) -> Any:
            calls.append((h.shape, f.shape, a.shape))
            raise _StoppedError

    monkeypatch.setattr(coupled, "_daqp_model", lambda: (StandIn(), [None, None, None]))
    chain = restored["chain"]
    with pytest.raises(_StoppedError):
        for k in range(120, 140):  # the next MPC sample solves with the miscue QP
            chain.step(np.array([-6.0, 0.0, 9.81]), np.zeros(3), k * DT)
    assert calls == [((1, 1), (nvar,), (n_rows, nvar))]
