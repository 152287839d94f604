"""Saved FMU state as data: the object graph of a slave written and read without running code.

An FMU's state (``fmi2GetFMUstate`` / ``fmi2SerializeFMUstate``) is the slave's attributes:
numbers, strings, numpy arrays, containers and the library's own objects (the algorithm,
the safety layer, the filters). They are written with :mod:`pickle` (protocol 4) and read
back by :class:`StateUnpickler`, which admits a small subset of pickle in which a blob
describes data only:

* **objects of our own classes** (:data:`STATE_TYPES`, an explicit list) are created by
  ``object.__new__`` (never their constructor) and given their attribute dictionary
  (never their ``__setstate__``); an enum member is looked up by its value;
* **numpy arrays, dtypes and scalars** through numpy's own reconstructors, numeric dtypes
  only (no object arrays); python-control's ``StateSpace`` through :func:`_rebuild_state_space`
  from checked float matrices;
* **builtin containers** (list, tuple, dict, set, frozenset, ``collections.deque``,
  ``OrderedDict``), ``complex`` and ``slice`` of such values.

Everything else is refused before it runs: any other global (``os.system``,
``builtins.eval``, ``copyreg._reconstructor``, ``bytearray``, another build's modules, a
function of the library), a constructor call (REDUCE) of any class that is not one of the
data constructors above, the opcodes that call methods of arbitrary objects (APPEND,
SETITEM, ADDITEMS on anything but a list, dict or set; INST, OBJ, EXT*, persistent ids,
out-of-band buffers, BYTEARRAY8). A blob is at most :data:`MAX_STATE_BYTES` long, and
nothing in it allocates more than its own size (no ``bytearray(n)``, no ``numpy.zeros``).

:func:`check_types` then checks every attribute of every object read against the running
instance (the schema): see its docstring. No FMI import here (library layer rule); the
header (format, version, FMU, build, SHA-256) is ``fmu_src/fmu_common.py``'s.
"""

from __future__ import annotations

import collections
import dataclasses
import enum
import io
import pickle
import sys
from collections.abc import Iterator, Mapping
from collections.abc import Set as AbstractSet
from typing import Any, ClassVar

import numpy as np

__all__ = [
    "MAX_STATE_BYTES",
    "STATE_DECLARATIONS",
    "STATE_TYPES",
    "ClassSchema",
    "Declared",
    "Schema",
    "StateError",
    "StateUnpickler",
    "check_kind",
    "check_types",
    "declared",
    "dump_state",
    "kind",
    "library_classes",
    "load_state",
    "schema_of",
]

#: Largest serialised state read [bytes] (the largest measured, the MPC with active leg
#: limits, is 0.3 MB; a coupled six-DOF MPC a few MB).
MAX_STATE_BYTES = 64 * 2**20

#: This package's name: ``cueing`` or, inside an FMU, the vendored ``cueing_<build>``.
_PACKAGE = __name__.rpartition(".")[0] or "cueing"

#: The library classes a saved state may hold (module relative to the package, class).
#: A class missing here makes the roll-back tests (tests/test_fmu_state.py) fail with
#: "the state names ..., which is not a type of this FMU": add it when a slave keeps one.
STATE_TYPES: tuple[tuple[str, str], ...] = (
    ("algorithms.base", "Phase"),
    ("algorithms.base", "PlatformDemand"),
    ("algorithms.bumpless", "BumplessDesign"),
    ("algorithms.classical", "ClassicalWashout"),
    ("algorithms.classical", "ClassicalWashoutParameters"),
    ("algorithms.lqg", "LQGCueing"),
    ("algorithms.lqg", "LQGDesign"),
    ("algorithms.lqg", "LQGParameters"),
    ("algorithms.lqg_coupled", "CoupledLQGDesign"),
    ("algorithms.mpc.coupled", "MPCCueing"),
    ("algorithms.mpc.coupled", "_CoupledQP"),
    ("algorithms.mpc.preview", "LapPreview"),
    ("algorithms.mpc.surge", "MPCParameters"),
    ("hexapod", "ActuatorLimits"),
    ("hexapod", "Hexapod"),
    ("hexapod", "HexapodGeometry"),
    ("noc", "NOCReplay"),
    ("noc", "NOCResult"),
    ("phases", "PhaseSchedule"),
    ("phases", "PhaseSwitcher"),
    ("platform", "MotionSystem"),
    ("platform", "ServoParameters"),
    ("safety", "FaultCode"),
    ("safety", "SafeCueing"),
    ("safety", "SafetyLayer"),
    ("vehicle", "VehicleMotion"),
    ("vestibular", "CanalParameters"),
    ("vestibular", "OtolithParameters"),
    ("vestibular", "PerceptionThresholds"),
    ("vestibular", "VestibularFilter"),
    ("vestibular", "VestibularParameters"),
    ("vestibular", "_ModalBlock"),
)


@dataclasses.dataclass(frozen=True)
class Declared:
    """What a saved state of one library class may hold where it differs from the running
    instance's form, declared per class (:data:`STATE_DECLARATIONS`), never learned from
    what this process has run: a state saved in one process restores into a fresh one.

    ``optional``: the attributes that may be ``None`` (nowhere else is ``None`` admitted
    where the running instance holds a value). ``sentinel``: the float attributes that
    may be an infinity (a "never" time; NaN never). ``shapes``: the arrays whose shape
    changes while running, with their rule: an optional dtype (default float64), then
    the size of each dimension, ``None`` for one that varies (the MPC's plan has the onset
    or the miscue horizon's length by phase; its QP cache holds one entry per horizon).
    An array of another shape than the running instance's is admitted only by its rule.
    ``variable_keys``: the dictionaries whose key set changes while running (caches keyed
    by horizon); every other dictionary has the running instance's keys, no more, no
    fewer. ``free_sizes``: every array of the class may have other sizes (its dtype and
    number of dimensions fixed): a class whose arrays all scale with a horizon (the MPC's
    condensed QP, one per horizon in its cache), robust to an attribute added later; its
    owner's ``check`` then checks them in full. ``check``: the name of a method of the
    class, called on the restored object after the structural check with the running
    instance's object of the same setup (or None where there is none, or the setup
    differs); it raises ValueError naming what is inconsistent (the MPC: every cached QP
    against the one built for its horizons, before the solver sees it)."""

    optional: AbstractSet[str] = frozenset()
    sentinel: AbstractSet[str] = frozenset()
    shapes: Mapping[str, tuple[Any, ...]] = dataclasses.field(default_factory=dict)
    variable_keys: AbstractSet[str] = frozenset()
    free_sizes: bool = False
    check: str = ""

    def __post_init__(self) -> None:
        for name in ("optional", "sentinel", "variable_keys"):
            object.__setattr__(self, name, frozenset(getattr(self, name)))


def _plan_of(*names: str, columns: tuple[int | None, ...] = ()) -> dict[str, tuple[Any, ...]]:
    return {n: (None, *columns) for n in names}


#: A size set by a horizon (either phase's), by the constraints of one or by the number of
#: freedoms the MPC moves (1 for surge only, 6 for all).
_N = None
#: Per library class (module relative to the package, class name), what a state of it may
#: hold beyond the running instance's form (:class:`Declared`). Every class of
#: :data:`STATE_TYPES` but the enums has an entry; tests/test_state_format.py checks the
#: entries against runs of every algorithm with phase switches (an attribute found None,
#: infinite, of a changing shape or key set must be declared here).
STATE_DECLARATIONS: dict[tuple[str, str], Declared] = {
    ("algorithms.base", "PlatformDemand"): Declared(),
    ("algorithms.bumpless", "BumplessDesign"): Declared(),
    ("algorithms.classical", "ClassicalWashout"): Declared(),
    ("algorithms.classical", "ClassicalWashoutParameters"): Declared(),
    # _pending: a phase switch asked for and not yet applied; last_transfer: the bumpless
    # transfer of the last switch, keyed by the blocks that switched
    ("algorithms.lqg", "LQGCueing"): Declared(
        optional={"_pending"}, variable_keys={"last_transfer"}
    ),
    ("algorithms.lqg", "LQGDesign"): Declared(),
    ("algorithms.lqg", "LQGParameters"): Declared(),
    ("algorithms.lqg_coupled", "CoupledLQGDesign"): Declared(),
    # the plan (None before the first solve) has the horizon of the phase it was made in;
    # the QP, reference-map and time-vector caches are keyed by horizon (checked in full
    # by MPCCueing.check_restored)
    ("algorithms.mpc.coupled", "MPCCueing"): Declared(
        optional={"_plan", "_plan_q", "_plan_qd", "last_solution", "_preview6", "lap_preview"},
        shapes=_plan_of("_plan", "_plan_q", "_plan_qd", "last_solution", columns=(_N,)),
        variable_keys={"_qp_cache", "_ref_maps6", "_taus"},
        check="check_restored",
    ),
    ("algorithms.mpc.coupled", "_CoupledQP"): Declared(optional={"sense"}, free_sizes=True),
    ("algorithms.mpc.preview", "LapPreview"): Declared(),
    ("algorithms.mpc.surge", "MPCParameters"): Declared(),
    ("hexapod", "ActuatorLimits"): Declared(),
    ("hexapod", "Hexapod"): Declared(),
    ("hexapod", "HexapodGeometry"): Declared(),
    ("noc", "NOCReplay"): Declared(),
    ("noc", "NOCResult"): Declared(optional={"reference_perception", "achieved_perception"}),
    ("phases", "PhaseSchedule"): Declared(),
    # "never" (-inf) until the first switch / lap distance; the car's cue at the end of
    # the onset (None until the first switch into the miscue phase)
    ("phases", "PhaseSwitcher"): Declared(
        optional={"_f_end_onset"}, sentinel={"_since", "_last_distance"}
    ),
    ("platform", "MotionSystem"): Declared(),
    ("platform", "ServoParameters"): Declared(),
    ("safety", "SafeCueing"): Declared(),
    ("safety", "SafetyLayer"): Declared(),
    ("vehicle", "VehicleMotion"): Declared(),
    ("vestibular", "CanalParameters"): Declared(),
    ("vestibular", "OtolithParameters"): Declared(),
    ("vestibular", "PerceptionThresholds"): Declared(),
    ("vestibular", "VestibularFilter"): Declared(),
    ("vestibular", "VestibularParameters"): Declared(),
    ("vestibular", "_ModalBlock"): Declared(),
}
_NOTHING = Declared()


def declared(cls: type) -> Declared:
    """The declaration of a library class (module names relative to this package)."""
    module = cls.__module__.removeprefix(_PACKAGE).lstrip(".")
    return STATE_DECLARATIONS.get((module, cls.__qualname__), _NOTHING)


class StateError(ValueError):
    """A saved state that is refused (nothing in it ran)."""


def _rebuild_state_space(a: Any, b: Any, c: Any, d: Any, dt: Any) -> Any:
    """python-control's ``StateSpace`` from its matrices (it holds two lambdas that pickle
    refuses; its constructor makes them anew). Called by the unpickler only with float
    matrices of matching shapes (:meth:`StateUnpickler._check_state_space`)."""
    import control

    return control.StateSpace(a, b, c, d, dt)


class _StatePickler(pickle.Pickler):
    """Pickler of a state: ``StateSpace`` is written as its matrices and attributes."""

    def reducer_override(self, obj: Any) -> Any:
        control = sys.modules.get("control")
        if control is not None and type(obj) is control.StateSpace:
            rest = {k: v for k, v in obj.__dict__.items() if k not in ("updfcn", "outfcn")}
            return _rebuild_state_space, (obj.A, obj.B, obj.C, obj.D, obj.dt), rest
        return NotImplemented


def dump_state(state: Any) -> bytes:
    """``state`` (an attribute table) as bytes that :func:`load_state` reads."""
    buffer = io.BytesIO()
    _StatePickler(buffer, protocol=4).dump(state)
    return buffer.getvalue()


# ---------------------------------------------------------------------- reading
_LOOKUP: dict[tuple[str, str], Any] = {}


def _data_globals() -> dict[tuple[str, str], Any]:
    """The only globals outside our classes a state may name: data constructors."""
    if _LOOKUP:
        return _LOOKUP
    found: dict[tuple[str, str], Any] = {
        ("builtins", "complex"): complex,
        ("builtins", "slice"): slice,
        ("builtins", "set"): set,
        ("builtins", "frozenset"): frozenset,
        ("collections", "deque"): collections.deque,
        ("collections", "OrderedDict"): collections.OrderedDict,
        ("numpy", "dtype"): np.dtype,
        ("numpy", "ndarray"): np.ndarray,
        (__name__, "_rebuild_state_space"): _rebuild_state_space,
    }
    for core in ("numpy._core", "numpy.core"):  # numpy 2 / numpy 1 module names
        mod = sys.modules.get(f"{core}.multiarray")
        for name in ("_reconstruct", "scalar"):
            if mod is not None and hasattr(mod, name):
                found[(f"{core}.multiarray", name)] = getattr(mod, name)
    for name in dir(np.dtypes):  # dtype classes (np.dtypes.Float64DType, ...)
        obj = getattr(np.dtypes, name)
        if isinstance(obj, type) and issubclass(obj, np.dtype):
            found[("numpy.dtypes", name)] = obj
    _LOOKUP.update(found)
    return _LOOKUP


def _our_classes() -> dict[tuple[str, str], type]:
    """:data:`STATE_TYPES` of this package, those already imported (nothing is imported
    while a state is read)."""
    out: dict[tuple[str, str], type] = {}
    for module, name in STATE_TYPES:
        full = f"{_PACKAGE}.{module}"
        obj = getattr(sys.modules.get(full), name, None)
        if isinstance(obj, type):
            out[(full, name)] = obj
    return out


#: Largest dimension of a StateSpace rebuilt from a state (the coupled designs have < 60).
_MAX_STATE_SPACE = 500
_NUMERIC_KINDS = "biufc"


#: The pure-Python unpickler (typeshed types it as the C one, which has no ``dispatch``).
_PyUnpickler: Any = pickle._Unpickler


class StateUnpickler(_PyUnpickler):
    """Pickle reader that builds data and never calls code named by the blob (module
    docstring). The pure-Python unpickler is used because its opcodes can be replaced
    one by one: the C unpickler offers only ``find_class``, and a class it returns may
    then be called by REDUCE (its constructor runs)."""

    dispatch: ClassVar[dict[int, Any]] = dict(_PyUnpickler.dispatch)

    def __init__(self, data: bytes) -> None:
        if len(data) > MAX_STATE_BYTES:
            raise StateError(f"{len(data)} bytes, more than the {MAX_STATE_BYTES} read")
        super().__init__(io.BytesIO(data))
        self._globals = _data_globals()
        self._classes = _our_classes()
        self._class_set = set(self._classes.values())
        self._reconstruct = {v for (m, n), v in self._globals.items() if n == "_reconstruct"}
        self._scalar = {v for (m, n), v in self._globals.items() if n == "scalar"}

    def find_class(self, module: str, name: str) -> Any:
        found = self._globals.get((module, name)) or self._classes.get((module, name))
        if found is None:
            raise StateError(f"the state names {module}.{name}, which is not a type of this FMU")
        self.named[id(found)] = f"{module}.{name}"
        return found

    def load(self) -> Any:
        """The object graph; refused if a class or function it names (to build data) is
        itself a value in it (an attribute holding ``SafetyLayer`` or ``numpy.ndarray``
        would be called by the slave's code)."""
        self.named: dict[int, str] = {}
        root = super().load()
        if self.named:
            for x in _objects(root):
                if id(x) in self.named:
                    self._refuse(f"value {self.named[id(x)]} (a class or function, not data)")
        return root

    # -- opcodes that would call code -----------------------------------------------
    def _refuse(self, what: str) -> None:
        raise StateError(f"the state holds a {what}, which a state of this FMU never does")

    def load_reduce(self) -> None:
        stack = self.stack
        args = stack.pop()
        func = stack[-1]
        if not isinstance(args, tuple):
            self._refuse("call with non-tuple arguments")
        stack[-1] = self._call(func, args)

    def _call(self, func: Any, args: tuple[Any, ...]) -> Any:
        if func in self._reconstruct:  # numpy: _reconstruct(ndarray, (0,), b'b')
            if len(args) != 3 or args[0] is not np.ndarray or args[1] != (0,):
                self._refuse("numpy array of another kind")
            return func(*args)
        if func in self._scalar:  # numpy scalar(dtype, bytes)
            if (
                len(args) != 2
                or not isinstance(args[0], np.dtype)
                or args[0].kind not in _NUMERIC_KINDS
                or not isinstance(args[1], bytes)
            ):
                self._refuse("numpy scalar of a non-numeric type")
            return func(*args)
        if func is np.dtype:
            if not (
                1 <= len(args) <= 3
                and isinstance(args[0], str)
                and all(isinstance(a, bool) for a in args[1:])
            ):
                self._refuse("numpy dtype of another form")
            dtype = np.dtype(args[0])
            if dtype.kind not in _NUMERIC_KINDS:
                self._refuse(f"non-numeric numpy dtype {args[0]!r}")
            return func(*args)
        if func is _rebuild_state_space:
            self._check_state_space(args)
            return func(*args)
        if func in (complex, slice, set, frozenset, collections.OrderedDict, collections.deque):
            if func is collections.deque:
                ok = len(args) <= 2 and all(type(a) in (list, tuple) for a in args[:1])
                ok = ok and (len(args) < 2 or args[1] is None or type(args[1]) is int)
            elif func in (set, frozenset, collections.OrderedDict):
                ok = len(args) <= 1 and all(type(a) in (list, tuple) for a in args)
            else:
                ok = len(args) <= 3 and all(_is_plain_number(a) or a is None for a in args)
            if not ok:
                self._refuse(f"{func.__name__} of other arguments than data")
            return func(*args)
        if isinstance(func, type) and func in self._class_set and issubclass(func, enum.Enum):
            if len(args) != 1 or type(args[0]) not in (int, str):
                self._refuse(f"{func.__name__} member of another value")
            return func(args[0])  # a lookup of the member by value
        name = getattr(func, "__qualname__", type(func).__name__)
        self._refuse(f"call of {name} (only data is read: an object is never constructed)")

    def _check_state_space(self, args: tuple[Any, ...]) -> None:
        if len(args) != 5 or not all(
            isinstance(m, np.ndarray) and m.ndim == 2 and m.dtype == np.float64 for m in args[:4]
        ):
            self._refuse("StateSpace of other matrices than float arrays")
        a, b, c, d = args[:4]
        n, m, p = a.shape[0], b.shape[1], c.shape[0]
        if not (
            a.shape == (n, n)
            and b.shape == (n, m)
            and c.shape == (p, n)
            and d.shape == (p, m)
            and max(n, m, p) <= _MAX_STATE_SPACE
        ):
            self._refuse("StateSpace of inconsistent or too large matrices")
        if not all(np.isfinite(x).all() for x in args[:4]):
            self._refuse("StateSpace with a non-finite matrix entry")
        dt = args[4]
        if not (dt is None or type(dt) is bool or _is_plain_number(dt)):
            self._refuse("StateSpace of a non-numeric sample time")

    def load_newobj(self) -> None:
        args = self.stack.pop()
        cls = self.stack.pop()
        self.append(self._new(cls, args, {}))

    def load_newobj_ex(self) -> None:
        kwargs = self.stack.pop()
        args = self.stack.pop()
        cls = self.stack.pop()
        self.append(self._new(cls, args, kwargs))

    def _new(self, cls: Any, args: Any, kwargs: Any) -> Any:
        if cls not in self._class_set or issubclass(cls, enum.Enum):
            self._refuse(f"new object of {getattr(cls, '__qualname__', cls)!r}")
        if args != () or kwargs != {}:
            self._refuse(f"new {cls.__qualname__} with arguments")
        return object.__new__(cls)

    def load_build(self) -> None:
        stack = self.stack
        state = stack.pop()
        inst = stack[-1]
        if type(inst) is np.ndarray:
            self._check_array_state(state)
            inst.__setstate__(state)  # numpy's C code: checks the sizes against the data
            return
        if isinstance(inst, np.dtype):
            getattr(inst, "__setstate__")(state)  # numpy's C code  # noqa: B009
            return
        if isinstance(inst, enum.Enum):  # a process-wide singleton: never changed
            self._refuse(f"state for the enum member {inst!r}")
        if type(inst) in self._class_set:
            slots = None
            if type(state) is tuple and len(state) == 2:
                state, slots = state
            for table in (state, slots):
                if table is None:
                    continue
                if type(table) is not dict or not all(type(k) is str for k in table):
                    self._refuse(f"{type(inst).__qualname__} state that is not a name table")
            if slots:
                names: set[str] = set()
                for c in type(inst).__mro__:
                    declared = c.__dict__.get("__slots__", ())
                    names.update((declared,) if isinstance(declared, str) else declared)
                unknown = sorted(set(slots) - names)
                if unknown:
                    self._refuse(f"{type(inst).__qualname__} slot(s) {unknown} it does not have")
            inst.__dict__.update(state or {})
            for k, v in (slots or {}).items():
                object.__setattr__(inst, k, v)
            return
        if type(inst) is control_state_space():
            if type(state) is not dict or not all(type(k) is str for k in state):
                self._refuse("StateSpace state that is not a name table")
            # only the attributes its constructor made, never its two functions
            unknown = sorted(set(state) - (set(vars(inst)) - {"updfcn", "outfcn"}))
            if unknown:
                self._refuse(f"StateSpace attribute(s) {unknown} it does not have")
            inst.__dict__.update(state)
            # the matrices may come again in the table: checked as the rebuild's were
            self._check_state_space(
                (*(getattr(inst, m, None) for m in "ABCD"), getattr(inst, "dt", None))
            )
            return
        self._refuse(f"state for a {type(inst).__qualname__}")

    @staticmethod
    def _check_array_state(state: Any) -> None:
        if not (
            type(state) is tuple
            and len(state) == 5
            and isinstance(state[2], np.dtype)
            and state[2].kind in _NUMERIC_KINDS
            and type(state[4]) is bytes
        ):
            raise StateError("the state holds a numpy array that is not numeric data")

    def load_append(self) -> None:
        value = self.stack.pop()
        target = self.stack[-1]
        if type(target) not in (list, collections.deque):
            self._refuse(f"append to a {type(target).__qualname__}")
        target.append(value)

    def load_appends(self) -> None:
        items = self.pop_mark()
        target = self.stack[-1]
        if type(target) not in (list, collections.deque):
            self._refuse(f"append to a {type(target).__qualname__}")
        target.extend(items)

    def load_setitem(self) -> None:
        stack = self.stack
        value = stack.pop()
        key = stack.pop()
        self._set_items(stack[-1], [key, value])

    def load_setitems(self) -> None:
        items = self.pop_mark()
        self._set_items(self.stack[-1], items)

    def _set_items(self, target: Any, items: list[Any]) -> None:
        if type(target) not in (dict, collections.OrderedDict):
            self._refuse(f"item assignment to a {type(target).__qualname__}")
        for i in range(0, len(items), 2):
            key = items[i]
            if not _is_plain_key(key):
                self._refuse(f"dictionary key of type {type(key).__qualname__}")
            target[key] = items[i + 1]

    def load_additems(self) -> None:
        items = self.pop_mark()
        target = self.stack[-1]
        if type(target) is not set:
            self._refuse(f"set items added to a {type(target).__qualname__}")
        for item in items:
            if not _is_plain_key(item):
                self._refuse(f"set member of type {type(item).__qualname__}")
        target.update(items)

    def load_frozenset(self) -> None:
        items = self.pop_mark()
        if not all(_is_plain_key(i) for i in items):
            self._refuse("frozenset of other members than plain values")
        self.append(frozenset(items))

    def _no_code(self) -> None:
        raise StateError("the state uses a pickle operation that can run code; refused")


def control_state_space() -> Any:
    control = sys.modules.get("control")
    return None if control is None else control.StateSpace


def _is_plain_number(x: Any) -> bool:
    return type(x) in (int, float) or (isinstance(x, np.generic) and x.dtype.kind in "biuf")


#: Largest number of values in one key (a tuple counts its members, nested ones too) and
#: its deepest tuple nesting: a key built of shared tuples (DUP + TUPLE2 ...) would
#: otherwise cost exponential time to check and hash for a blob of a hundred bytes.
MAX_KEY_NODES = 64
MAX_KEY_DEPTH = 4


def _is_plain_key(x: Any) -> bool:
    """A dictionary key or set member a state may hold: its hash runs no code of ours, and
    it is small (:data:`MAX_KEY_NODES`, :data:`MAX_KEY_DEPTH`)."""
    budget = [MAX_KEY_NODES]

    def plain(v: Any, depth: int) -> bool:
        budget[0] -= 1
        if budget[0] < 0:
            return False
        if v is None or type(v) in (str, bytes, bool, int, float) or isinstance(v, enum.Enum):
            return True
        if type(v) is tuple:
            return depth < MAX_KEY_DEPTH and all(plain(e, depth + 1) for e in v)
        return isinstance(v, np.generic) and v.dtype.kind in "biuf"

    return plain(x, 0)


_D = StateUnpickler.dispatch
for _op, _method in (
    (pickle.REDUCE, StateUnpickler.load_reduce),
    (pickle.NEWOBJ, StateUnpickler.load_newobj),
    (pickle.NEWOBJ_EX, StateUnpickler.load_newobj_ex),
    (pickle.BUILD, StateUnpickler.load_build),
    (pickle.APPEND, StateUnpickler.load_append),
    (pickle.APPENDS, StateUnpickler.load_appends),
    (pickle.SETITEM, StateUnpickler.load_setitem),
    (pickle.SETITEMS, StateUnpickler.load_setitems),
    (pickle.ADDITEMS, StateUnpickler.load_additems),
    (pickle.FROZENSET, StateUnpickler.load_frozenset),
):
    _D[_op[0]] = _method
for _op in (
    pickle.INST,
    pickle.OBJ,
    pickle.EXT1,
    pickle.EXT2,
    pickle.EXT4,
    pickle.PERSID,
    pickle.BINPERSID,
    pickle.BYTEARRAY8,
    pickle.NEXT_BUFFER,
    pickle.READONLY_BUFFER,
):
    _D[_op[0]] = StateUnpickler._no_code
del _D, _op, _method


def load_state(data: bytes) -> Any:
    """The object graph of ``data`` (raise :class:`StateError` with the reason)."""
    try:
        return StateUnpickler(bytes(data)).load()
    except StateError:
        raise
    except RecursionError as exc:
        raise StateError("its data nests too deep") from exc
    except Exception as exc:
        raise StateError(f"unreadable data ({type(exc).__name__}: {exc})") from exc


# ---------------------------------------------------------------------- schema
@dataclasses.dataclass
class ClassSchema:
    """What the objects of one library class held in this process: the attribute-name
    sets seen and, per attribute, the kinds (:func:`kind`) seen. Used only where the
    running instance holds no object of the class to compare with (a state of another
    algorithm); what may differ from the running instance's form (None, an infinity, a
    changing shape or key set) is the class's declaration (:func:`declared`), never
    learned."""

    names: set[frozenset[str]] = dataclasses.field(default_factory=set)
    kinds: dict[str, set[str]] = dataclasses.field(default_factory=dict)


#: A schema: per library class, what its objects held (:func:`schema_of`).
Schema = dict[type, ClassSchema]


def kind(x: Any, classes: set[type] | frozenset[type] = frozenset()) -> str:
    """The schema kind of a value: ``none``, ``bool``, ``number``, ``array <dtype> shape
    <shape>``, ``enum <class>``, ``library object <class>`` (of ``classes``),
    ``StateSpace <n> <m> <p>`` or the builtin type's name."""
    if x is None:
        return "none"
    if type(x) is bool or type(x) is np.bool_:
        return "bool"
    if isinstance(x, enum.Enum):
        return f"enum {type(x).__qualname__}"
    if _is_plain_number(x):
        return "number"
    if isinstance(x, np.ndarray):
        return f"array {x.dtype.str} shape {x.shape}"
    if type(x) in classes:
        return f"library object {type(x).__qualname__}"
    if control_state_space() is not None and type(x) is control_state_space():
        return f"StateSpace {x.nstates} {x.ninputs} {x.noutputs}"
    return type(x).__qualname__


def _objects(root: Any) -> Iterator[Any]:
    """Every object of a graph (each once), containers included; arrays are leaves."""
    seen: set[int] = set()
    stack = [root]
    while stack:
        x = stack.pop()
        if id(x) in seen or x is None or isinstance(x, (str, bytes, int, float, np.ndarray)):
            continue
        seen.add(id(x))
        yield x
        if isinstance(x, dict):
            stack.extend(x.values())
        elif isinstance(x, (list, tuple, set, frozenset, collections.deque)):
            stack.extend(x)
        elif hasattr(x, "__dict__") and not isinstance(x, type):
            stack.extend(vars(x).values())


def library_classes() -> set[type]:
    """The imported :data:`STATE_TYPES` of this package."""
    return set(_our_classes().values())


def _is_library_object(x: Any, classes: set[type]) -> bool:
    return type(x) in classes and not isinstance(x, enum.Enum)


def schema_of(root: Any, into: Schema | None = None) -> Schema:
    """Add the attribute names and kinds of every library object in the graph ``root`` to
    ``into``."""
    schema: Schema = {} if into is None else into
    classes = library_classes()
    for x in _objects(root):
        if _is_library_object(x, classes):
            table = schema.setdefault(type(x), ClassSchema())
            table.names.add(frozenset(vars(x)))
            for k, v in vars(x).items():
                table.kinds.setdefault(k, set()).add(kind(v, classes))
    return schema


@dataclasses.dataclass(frozen=True)
class _Field:
    """The declaration of one attribute (:class:`Declared`), or of nothing (a value that
    is no library object's attribute: the running instance's form exactly)."""

    optional: bool = False
    sentinel: bool = False
    shape: tuple[Any, ...] | None = None
    variable_keys: bool = False
    free_size: bool = False


_FREE = _Field()


def _field(table: Declared, name: str) -> _Field:
    return _Field(
        optional=name in table.optional,
        sentinel=name in table.sentinel,
        shape=table.shapes.get(name),
        variable_keys=name in table.variable_keys,
        free_size=table.free_sizes,
    )


def _rule_parts(rule: tuple[Any, ...]) -> tuple[np.dtype[Any], tuple[int | None, ...]]:
    if rule and isinstance(rule[0], str):
        return np.dtype(rule[0]), tuple(rule[1:])
    return np.dtype(np.float64), tuple(rule)


def _shape_text(rule: tuple[Any, ...]) -> str:
    dtype, shape = _rule_parts(rule)
    dims = ["any" if n is None else str(n) for n in shape]
    return f"{dtype.str} shape (" + ", ".join(dims) + ("," if len(dims) == 1 else "") + ")"


def _check_shape(where: str, value: Any, rule: tuple[Any, ...]) -> None:
    """``value`` is an array of the declared shape ``rule`` (:class:`Declared`)."""
    dtype, shape = _rule_parts(rule)
    if not (
        isinstance(value, np.ndarray)
        and value.dtype == dtype
        and value.ndim == len(shape)
        and all(n is None or n == m for n, m in zip(shape, value.shape, strict=True))
    ):
        raise StateError(
            f"{where}: holds a {kind(value)}, expected a array {_shape_text(rule)} (the "
            "shape its class declares)"
        )


def _is_infinite(x: Any) -> bool:
    return isinstance(x, (float, np.floating)) and bool(np.isinf(x))


def check_kind(
    where: str, value: Any, seen: set[str], classes: set[type], field: _Field = _FREE
) -> None:
    """``value`` has one of the kinds ``seen``; ``None`` only for an attribute declared
    optional, an infinity only for one declared a sentinel, an array of a declared shape
    by its rule (``field``)."""
    if value is None:
        if field.optional:
            return
        raise StateError(
            f"{where}: None, where this FMU's class holds a value (None is admitted only "
            "for an attribute its class declares optional)"
        )
    if field.shape is not None and isinstance(value, np.ndarray):
        _check_shape(where, value, field.shape)
        return
    if _is_infinite(value) and not field.sentinel:
        raise StateError(f"{where}: {value!r}, a non-finite number where this FMU's is finite")
    found = kind(value, classes)
    if field.free_size and isinstance(value, np.ndarray):  # sizes free: dtype and ndim
        found, seen = _ndim_kind(found), {_ndim_kind(k) for k in seen}
    if found in seen:
        return
    raise StateError(f"{where}: holds a {found}, expected a " + " or a ".join(sorted(seen)))


def _ndim_kind(text: str) -> str:
    """``array <dtype> shape (a, b)`` as ``array <dtype> ndim 2`` (other kinds as they are)."""
    head, sep, shape = text.partition(" shape (")
    if not (sep and head.startswith("array ")):
        return text
    return f"{head} ndim {len([d for d in shape.rstrip(')').split(',') if d.strip()])}"


def _is_finite_number(x: Any) -> bool:
    return not (isinstance(x, (float, np.floating)) and not np.isfinite(x))


class _Checker:
    """The structural comparison of :func:`check_types`."""

    def __init__(self, schema: Schema, classes: set[type], same_setup: bool) -> None:
        self.schema = schema
        self.classes = classes
        self.same_setup = same_setup
        self.done: set[tuple[int, int]] = set()
        self.by_schema: set[int] = set()

    def like(self, where: str, new: Any, cur: Any, field: _Field = _FREE) -> None:
        """``new`` (restored) has the form of ``cur`` (the running instance's value), but
        where ``field`` (the declaration of the attribute, :class:`Declared`) admits
        ``None``, an infinity, another shape by its rule or another key set."""
        if new is None:
            if cur is None or field.optional:
                return
            raise StateError(
                f"{where}: None where this FMU holds a {kind(cur, self.classes)} (None is "
                "admitted only for an attribute its class declares optional)"
            )
        pair = (id(new), id(cur))
        if pair in self.done:
            return
        self.done.add(pair)
        classes = self.classes
        if cur is None:  # nothing to compare with here: the declaration and the schema
            if field.shape is not None:
                _check_shape(where, new, field.shape)
            if _is_infinite(new) and not field.sentinel:
                raise StateError(f"{where}: {new!r}, a non-finite number where none is declared")
            self.data(where, new)
            return
        found, expected = kind(new, classes), kind(cur, classes)
        if _is_library_object(cur, classes):
            if type(new) is type(cur) and self.same_setup:
                self.same_attributes(where, new, set(vars(cur)))
                table = declared(type(cur))
                for k, v in vars(new).items():
                    self.like(_attribute(where, k), v, vars(cur)[k], _field(table, k))
                self.consistent(where, new, cur)
            elif _is_library_object(new, classes):
                self.data(where, new)  # another class where one was (another algorithm)
            else:
                raise StateError(f"{where}: holds a {found}, expected a {expected}")
            return
        if field.shape is not None and isinstance(cur, np.ndarray) and found != expected:
            _check_shape(where, new, field.shape)  # a shape that changes while running
        else:
            if isinstance(cur, np.ndarray) and (not self.same_setup or field.free_size):
                found, expected = (f"array {x.dtype.str} ndim {x.ndim}" for x in (new, cur))
            if found != expected:
                raise StateError(f"{where}: holds a {found}, expected a {expected}")
        finite_here = isinstance(cur, (float, np.floating)) and np.isfinite(cur)
        sentinel = field.sentinel and _is_infinite(new)
        if finite_here and not _is_finite_number(new) and not sentinel:
            raise StateError(f"{where}: {new!r}, a non-finite number where this FMU's is finite")
        if isinstance(cur, dict):
            if not field.variable_keys and set(new) != set(cur):
                missing = sorted(map(repr, set(cur) - set(new)))
                extra = sorted(map(repr, set(new) - set(cur)))
                raise StateError(
                    f"{where}: a dictionary with other keys than this FMU's (missing "
                    f"[{', '.join(missing)}], extra [{', '.join(extra)}])"
                )
            for k, v in new.items():
                self.like(_item(where, k), v, cur.get(k))
        elif isinstance(cur, (list, tuple, collections.deque)):
            if len(new) == len(cur):
                for i, (v, c) in enumerate(zip(new, cur, strict=True)):
                    self.like(f"{where}[{i}]", v, c)
            elif type(cur) is tuple:
                raise StateError(f"{where}: a tuple of {len(new)} values, expected {len(cur)}")
            else:
                for i, v in enumerate(new):
                    self.data(f"{where}[{i}]", v)

    def same_attributes(self, where: str, new: Any, names: set[str]) -> None:
        have = set(vars(new))
        if have != names:
            missing, extra = sorted(names - have), sorted(have - names)
            raise StateError(
                f"{where}: a {type(new).__qualname__} with other attributes than this FMU's "
                f"(missing {missing}, extra {extra})"
            )

    def data(self, where: str, new: Any) -> None:
        """``new`` where the running instance has nothing to compare with: its library
        objects (each once) against the schema of their class and its declaration."""
        classes = self.classes
        for x in _objects(new):
            if not _is_library_object(x, classes) or id(x) in self.by_schema:
                continue
            self.by_schema.add(id(x))
            name = type(x).__qualname__
            table = self.schema.get(type(x))
            if table is None:
                raise StateError(
                    f"{where}: holds a {name}, which this FMU instance neither holds nor "
                    "saved: restore into an instance set up as the saved run (its "
                    "parameters, e.g. the algorithm)"
                )
            names = frozenset(vars(x))
            if names not in table.names:
                known = min(table.names, key=lambda n: len(n ^ names))
                missing, extra = sorted(known - names), sorted(names - known)
                raise StateError(
                    f"{where}: a {name} with other attributes than this FMU's "
                    f"(missing {missing}, extra {extra})"
                )
            decl = declared(type(x))
            for k, v in vars(x).items():
                check_kind(f"{where} ({name}.{k})", v, table.kinds[k], classes, _field(decl, k))
            self.consistent(f"{where} ({name})", x, None)

    def consistent(self, where: str, new: Any, running: Any) -> None:
        """The class's own check of a restored object (:class:`Declared` ``check``)."""
        method = declared(type(new)).check
        if not method:
            return
        try:
            getattr(type(new), method)(new, running)  # the class's method, never the blob's
        except (ValueError, TypeError, AttributeError, KeyError, IndexError) as exc:
            raise StateError(f"{where or type(new).__qualname__}: {exc}") from exc


def _attribute(where: str, name: str) -> str:
    return f"{where}.{name}" if where else name


def _item(where: str, key: Any) -> str:
    """``where[key]``; a key of the top-level attribute table is the attribute's name."""
    return f"{where}[{key!r}]" if where else str(key)


def check_types(restored: Any, current: Any, schema: Schema, same_setup: bool = True) -> None:
    """``restored`` (a loaded state) against ``current`` (the running instance's state),
    the declarations of the library classes (:data:`STATE_DECLARATIONS`) and ``schema``
    (:func:`schema_of` of the running instance and of the states saved by this process).

    Compared path by path with the running instance: a library object of the same class
    has the same attribute names; an array the same shape and dtype (an attribute whose
    class declares a shape rule: that rule, e.g. the MPC's plan of either horizon); a
    number, str, bool, enum, container the same kind; a dictionary the same keys (unless
    declared of variable keys: a cache); a tuple the same length; a float finite where the
    running instance's is (an infinity where declared a sentinel); ``None`` only where the
    running instance holds ``None`` or the class declares the attribute optional. Where
    the running instance holds ``None`` or another library class (a state of another
    algorithm restored into a fresh instance), or a list of another length: every library
    object there is checked against the schema of its class (a class the schema has not
    seen is refused; an attribute-name set it has not seen is refused; each attribute's
    kind one seen, but ``None``, infinities and shapes by the declaration alone).
    ``same_setup`` False (the state was saved with other parameters than the running
    instance's, which set sizes: a manoeuvre's length, an LQG's order, an MPC's horizons):
    every library object is checked against the schema of its class, and the arrays
    outside library objects by dtype and number of dimensions. Raise :class:`StateError`
    naming the class or path, the attribute, the kind found and the kinds expected."""
    try:
        _Checker(schema, library_classes(), same_setup).like("", restored, current)
    except StateError:
        raise
    except (TypeError, ValueError, AttributeError, RecursionError) as exc:  # never a crash
        raise StateError(f"its structure is not comparable ({type(exc).__name__}: {exc})") from exc
