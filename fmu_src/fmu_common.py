"""Shared machinery of our pythonfmu slaves (FMI layer only, no algorithm code).

Every slave derives from :class:`CueingSlave`, which adds what pythonfmu 0.7 leaves out:

* units and descriptions on every variable, written as ``UnitDefinitions`` and ``unit``
  attributes in the modelDescription (pythonfmu writes neither);
* ``ModelStructure/InitialUnknowns`` (pythonfmu writes only ``Outputs``, which makes
  ``fmpy.validation.validate_fmu`` fail);
* parameter validation with a logged message naming the parameter and its allowed range;
* exceptions inside a slave logged with their traceback before they reach pythonfmu's
  C layer (which otherwise reports only "unknown error");
* save/restore of the *whole* internal state through ``fmi2GetFMUstate``/``fmi2SetFMUstate``
  and its serialisation (pythonfmu's default saves only registered variables);
* a fixed internal sample time: ``do_step`` advances ``round(step_size / dt)`` internal
  samples and refuses a step that is not an integer multiple of ``dt``.

``build_fmu.py`` copies this module into each FMU under a unique name
(``fmu_common_<model>``) so that FMUs built from different versions can share one Python
interpreter without clashing.
"""

from __future__ import annotations

import ctypes
import importlib
import math
import os
import sys
import traceback
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, ClassVar
from xml.etree.ElementTree import Element, SubElement

from pythonfmu import Boolean, Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real, String
from pythonfmu.enums import Fmi2Initial, Fmi2Status


def _environment_site_packages(prefix: str) -> list[str]:
    """purelib and platlib of the environment at ``prefix`` for the running Python version."""
    import sysconfig

    scheme_vars = {"base": prefix, "platbase": prefix}
    paths = (sysconfig.get_path(k, vars=scheme_vars) for k in ("purelib", "platlib"))
    return list(dict.fromkeys(paths))


def find_python_environment(resources: str | None = None) -> tuple[str, list[str], bool] | None:
    """The environment whose packages an FMU interpreter uses, in this documented order
    (docs/fmu-vendor.md, "Portable FMUs"):

    1. ``CUEING_FMU_PYTHON_ENV``: the prefix of an environment named by the user;
    2. the build environment recorded in ``resources/python_env.json``, if it still exists;
    3. the active virtual environment (``VIRTUAL_ENV``) or conda environment
       (``CONDA_PREFIX``) of the host process;
    4. ``python3`` on ``PATH`` (its prefix), if it is the same Python version.

    Returns (prefix, its site-packages folders that exist, keep the base installation's own
    site-packages), or None when none is found (then the running interpreter's own paths
    must hold the packages).
    """
    import json
    import os
    import shutil
    import subprocess
    from pathlib import Path

    env_file = Path(resources or Path(__file__).resolve().parent) / "python_env.json"
    recorded = json.loads(env_file.read_text(encoding="utf-8")) if env_file.is_file() else {}
    override = os.environ.get("CUEING_FMU_PYTHON_ENV")
    if override:
        return override, [p for p in _environment_site_packages(override) if os.path.isdir(p)], True
    if recorded:
        existing = [p for p in recorded.get("site_packages", []) if os.path.isdir(p)]
        if existing:
            return recorded["prefix"], existing, bool(recorded["include_system_site_packages"])
    for variable in ("VIRTUAL_ENV", "CONDA_PREFIX"):
        prefix = os.environ.get(variable)
        if prefix:
            found = [p for p in _environment_site_packages(prefix) if os.path.isdir(p)]
            if found:
                return prefix, found, variable == "CONDA_PREFIX"
    python3 = shutil.which("python3")
    if python3:
        try:
            done = subprocess.run(
                [python3, "-c", "import sys; print(sys.version_info[:2], sys.prefix)"],
                capture_output=True,
                text=True,
                timeout=20,
                check=True,
            )
            version, prefix = done.stdout.strip().split(") ", 1)
            if version + ")" == str(sys.version_info[:2]):
                found = [p for p in _environment_site_packages(prefix) if os.path.isdir(p)]
                if found:
                    return prefix, found, True
        except (OSError, ValueError, subprocess.SubprocessError):
            pass
    return None


def use_build_environment(resources: str | None = None) -> list[str]:
    """Put the site-packages of the environment found by :func:`find_python_environment`
    on ``sys.path``.

    In a non-Python host the interpreter is started by the FMU's binary shim
    (``fmu_src/shim/fmi2_shim.c``) from the *base* Python installation and does not see the
    virtual environment holding numpy, scipy, ... . Here, before anything but the standard
    library is imported, the environment's site-packages go in front of the base
    installation's, and the base installation's own (and the user's) site-packages are
    removed when the environment excluded them (``include-system-site-packages = false``).

    A host interpreter that runs in a virtual environment (fmpy, libcosimpy, ...) is left
    alone: its environment is the one the user chose. Returns the entries added.
    """
    import json
    import os
    import site
    from pathlib import Path

    env_file = Path(resources or Path(__file__).resolve().parent) / "python_env.json"
    if not env_file.is_file() or sys.prefix != sys.base_prefix:
        return []  # not inside a built FMU, or the host runs in a virtual environment
    recorded = json.loads(env_file.read_text(encoding="utf-8"))
    running = f"{sys.version_info.major}.{sys.version_info.minor}"
    if recorded["python"] != running:
        raise ImportError(
            f"this FMU was built with Python {recorded['python']} but runs in Python {running} "
            f"({sys.base_prefix}); install Python {recorded['python']} (docs/fmu-vendor.md, "
            "'Portable FMUs')"
        )
    found = find_python_environment(resources)
    if found is None:
        return []
    prefix, wanted, keep_system = found
    if os.path.realpath(prefix) == os.path.realpath(sys.prefix):
        return []  # the FMU runs in the interpreter of its own environment
    wanted = [p for p in wanted if p not in sys.path]
    if not wanted:
        return []  # done by an earlier FMU (its .pth files must not run twice)
    own = set(site.getsitepackages()) | {site.getusersitepackages()}
    before = list(sys.path)
    for path in wanted:
        site.addsitedir(path)  # appends it and what its .pth files name
    added = [p for p in sys.path if p not in before]
    rest = [p for p in before if keep_system or p not in own]
    first_site = next((i for i, p in enumerate(rest) if p in own), len(rest))
    sys.path[:] = rest[:first_site] + added + rest[first_site:]
    import importlib

    importlib.invalidate_caches()
    return added


#: Import name -> distribution name of the FMUs' runtime requirements.
_REQUIRED_MODULES = {"numpy": "numpy", "scipy": "scipy", "control": "control"}


def check_requirements(resources: str | None = None) -> None:
    """Raise ImportError naming every missing runtime requirement and the install command."""
    import importlib.util
    from pathlib import Path

    missing = [
        dist for mod, dist in _REQUIRED_MODULES.items() if importlib.util.find_spec(mod) is None
    ]
    if not missing:
        return
    folder = Path(resources or Path(__file__).resolve().parent)
    requirements = folder / "requirements.txt"
    raise ImportError(
        f"this FMU needs the Python package(s) {', '.join(missing)}, not found by Python "
        f"{sys.version_info.major}.{sys.version_info.minor} ({sys.prefix}); install the "
        f"FMU's requirements: python{sys.version_info.major}.{sys.version_info.minor} -m pip "
        f"install -r {requirements} (or `cueing fmu-env DIR` and CUEING_FMU_PYTHON_ENV=DIR; "
        "docs/fmu-vendor.md, 'Portable FMUs')"
    )


use_build_environment()
check_requirements()


def _import_control_without_slycot() -> None:
    """Import python-control inside the FMU without loading slycot.

    Loading slycot (and its bundled libgfortran) from inside a pythonfmu call corrupts the
    host's heap: the host aborts at exit in libgfortran's unit cleanup ("corrupted
    double-linked list", about one run in three with fmpy as host). python-control imports
    slycot eagerly, so the FMUs import it with slycot hidden; nothing they run at time-step
    or initialisation needs slycot. A host that imported control or slycot itself keeps them
    as they are. The side effect for a Python host that imports python-control only after
    our FMUs: its python-control runs without slycot.
    """
    if "control" in sys.modules or "slycot" in sys.modules:
        return
    sys.modules["slycot"] = None  # type: ignore[assignment]  # makes `import slycot` fail
    try:
        import control.exception

        control.exception.slycot_check()  # caches "no slycot" for python-control
    finally:
        if "slycot" in sys.modules and sys.modules["slycot"] is None:
            del sys.modules["slycot"]


_import_control_without_slycot()

# SI units used by our FMUs: name -> exponents of (kg, m, s, rad). Declared in
# UnitDefinitions with their BaseUnit so that importers can check connections.
UNITS: dict[str, dict[str, int]] = {
    "1": {},
    "s": {"s": 1},
    "m": {"m": 1},
    "m/s": {"m": 1, "s": -1},
    "m/s2": {"m": 1, "s": -2},
    "rad": {"rad": 1},
    "rad/s": {"rad": 1, "s": -1},
    "rad/s2": {"rad": 1, "s": -2},
    "1/s": {"s": -1},
    "kg": {"kg": 1},
    "m2": {"m": 2},
    "kg/m3": {"kg": 1, "m": -3},
    "Hz": {"s": -1},
    "1/s2": {"s": -2},
    "1/s4": {"s": -4},
    "1/s6": {"s": -6},
    "W": {"kg": 1, "m": 2, "s": -3},
}

DOF_NAMES: tuple[str, ...] = ("surge", "sway", "heave", "roll", "pitch", "yaw")
AXES: tuple[str, ...] = ("x", "y", "z")
N_LEGS = 6


def _messages() -> Any:
    """This FMU's copy of :mod:`cueing.fmu_messages` (plain numbers, closest names).

    Imported when this module is (:data:`_MESSAGES`), not on the first error: a later
    instance of the same build in one process finds the vendored package in
    ``sys.modules`` with the resources folder of the first instance, which the host may
    have removed since (fmpy does), so a submodule imported only then is not found.
    """
    return _MESSAGES


def _number(value: Any) -> str:
    """A number as a user reads it in a message: ``0.2``, not ``np.float64(0.19999999999999996)``
    (12 significant digits); integers as integers, other values as their ``repr``."""
    import numbers

    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        return repr(value)
    if isinstance(value, numbers.Integral):
        return str(int(value))
    return f"{float(value):.12g}"


class ParameterError(ValueError):
    """A parameter value outside its allowed range (reported at initialisation)."""


#: Log category of ParameterError messages. pythonfmu turns the exception into fmi2Fatal;
#: the FMU's binary shim (fmu_src/shim/fmi2_shim.c) sees a message in this category during
#: the failing call and returns fmi2Error instead (an error of this instance only).
PARAMETER_ERROR_CATEGORY = "logParameterError"

#: Log category of a fault a slave handled while computing the whole call (fault mode
#: entered, see CueingSlave.report_fault): the shim returns fmi2Warning for that call
#: instead of fmi2OK (pythonfmu 0.7 cannot return fmi2Warning from Python).
FAULT_WARNING_CATEGORY = "logFaultWarning"


def hold_module_namespace(namespace: dict[str, Any]) -> None:
    """Work around a pythonfmu 0.7 bug: call at the top level of every slave module.

    On each ``fmi2Instantiate`` pythonfmu's ``findClass`` imports the slave module, runs
    its source once more in that module's namespace and then releases a reference to the
    namespace that it never owned (``Py_DECREF`` of the borrowed ``PyModule_GetDict``).
    After enough instances, or at interpreter exit, the module namespace is freed while in
    use and the host crashes ("corrupted double-linked list"). Every execution of the module
    source calls this function once, so one extra reference per run balances each release.
    """
    ctypes.pythonapi.Py_IncRef(ctypes.py_object(namespace))


def _balance_pythonfmu_refcounts(slave: Fmi2Slave) -> None:
    """Work around a pythonfmu 0.7 bug before an exception leaves a slave method.

    pythonfmu's C++ ``handle_py_exception`` releases its references to the slave class,
    the slave instance and the log queue without clearing them, and ``fmi2FreeInstance``
    releases them a second time: the objects are freed while still in use and the host
    crashes later (seen as a segfault at interpreter shutdown). One extra reference per
    escaping exception keeps the counts balanced; the instance stays valid until it is freed.
    """
    for obj in (type(slave), slave, slave.log_queue):
        ctypes.pythonapi.Py_IncRef(ctypes.py_object(obj))


# ---------------------------------------------------------------------- saved FMU state
#: Saved FMU state: format name and version (docs/fmu-vendor.md, "Saved FMU state").
STATE_FORMAT = "cueing-fmu-state"
STATE_VERSION = 2  # 2: pickle protocol 4 read by cueing.state_format (1: protocol 5)
_STATE_MAGIC = b"CUEING-FMU-STATE\n"
#: Log category of a refused FMU state (fmi2SetFMUstate): the shim returns fmi2Error.
STATE_ERROR_CATEGORY = "logStateError"
#: This module's build: ``fmu_common_<model>_<source hash>`` in a built FMU (build_fmu.py),
#: and the name of the vendored library package next to it.
_BUILD = __name__.removeprefix("fmu_common").lstrip("_") or "source"
_LIBRARY_PACKAGE = "cueing" + (f"_{_BUILD}" if _BUILD != "source" else "")
_MESSAGES = importlib.import_module(f"{_LIBRARY_PACKAGE}.fmu_messages")


#: The state format (cueing/state_format.py: data only, read without running code).
_STATE = importlib.import_module(f"{_LIBRARY_PACKAGE}.state_format")
StateError = _STATE.StateError
#: Per slave class: the attribute kinds its library objects were seen with in this
#: process (cueing.state_format.schema_of), the schema a loaded state is checked against.
_SCHEMAS: dict[str, Any] = {}


def _state_header(model: str, payload: bytes) -> dict[str, Any]:
    import hashlib

    return {
        "format": STATE_FORMAT,
        "version": STATE_VERSION,
        "model": model,
        "build": _BUILD,
        "size": len(payload),
        "sha256": hashlib.sha256(payload).hexdigest(),
    }


def _state_to_bytes(state: Any) -> bytes:
    import json

    header = json.dumps(state["header"], sort_keys=True).encode("ascii")
    return _STATE_MAGIC + header + b"\n" + state["payload"]


def _state_from_bytes(data: bytes) -> dict[str, Any]:
    """Split a serialised state; never raises (pythonfmu's fmi2DeSerializeFMUstate cannot
    log): a malformed one comes back as ``{"refused": reason}`` for ``_set_fmu_state``."""
    import json

    data = bytes(data)
    if not data.startswith(_STATE_MAGIC):
        return {"refused": f"not a {STATE_FORMAT} (it starts with {data[:24]!r})"}
    end = data.find(b"\n", len(_STATE_MAGIC))
    try:
        header = json.loads(data[len(_STATE_MAGIC) : end].decode("ascii")) if end > 0 else None
    except (UnicodeDecodeError, ValueError):
        header = None
    if not isinstance(header, dict):
        return {"refused": "its header is not a JSON object on one line (truncated?)"}
    return {"header": header, "payload": data[end + 1 :]}


def _non_finite(value: Any, allow_nan: bool = False) -> str | None:
    """Where in ``value`` (an object graph of a saved state) a non-finite number is, or
    None. Arrays must be finite (NaN admitted with ``allow_nan``); a scalar may be
    infinite (sentinels such as "never": -inf), never NaN."""
    import numpy as np

    seen: set[int] = set()
    stack: list[tuple[str, Any]] = [("", value)]
    while stack:
        path, x = stack.pop()
        if isinstance(x, (float, np.floating)):
            if math.isnan(x) and not allow_nan:
                return path
            continue
        if isinstance(x, (complex, np.complexfloating)):
            if not (math.isfinite(x.real) and math.isfinite(x.imag)):
                return path
            continue
        if id(x) in seen or isinstance(x, (str, bytes, int, type(None))):
            continue
        seen.add(id(x))
        if isinstance(x, np.ndarray):
            if x.dtype.kind in "fc":
                bad = ~np.isfinite(x)
                if allow_nan:
                    bad &= ~np.isnan(x)
                if bad.any():
                    return f"{path}[{int(np.flatnonzero(bad.ravel())[0])}]"
            elif x.dtype.kind == "O":
                stack.extend((f"{path}[{i}]", v) for i, v in enumerate(x.ravel()))
        elif isinstance(x, dict):
            stack.extend((f"{path}[{k!r}]", v) for k, v in x.items())
        elif isinstance(x, (list, tuple, set, frozenset)) or hasattr(x, "maxlen"):
            stack.extend((f"{path}[{i}]", v) for i, v in enumerate(x))
        elif hasattr(x, "__dict__"):
            stack.extend((f"{path}.{k}", v) for k, v in vars(x).items())
    return None


def _rebase_library(resources: str | None) -> None:
    """Point the vendored library's loaded packages at this instance's resources folder.

    pythonfmu shares one interpreter per process: a second instance of the same build finds
    the library in ``sys.modules`` with the ``__path__`` of the first instance's resources
    folder, which the host may have removed since (fmpy does when it frees an instance). A
    submodule imported only later (e.g. the coupled MPC) would then not be found. Packages
    whose folders are all gone are pointed at the same package in ``resources``.
    """
    if not resources:
        return
    base = Path(resources) / _LIBRARY_PACKAGE
    if not base.is_dir():
        return
    for name, module in list(sys.modules.items()):
        if name != _LIBRARY_PACKAGE and not name.startswith(_LIBRARY_PACKAGE + "."):
            continue
        path = getattr(module, "__path__", None)
        if path is None or any(Path(p).is_dir() for p in path):
            continue
        folder = base.joinpath(*name.split(".")[1:])
        if folder.is_dir():
            module.__path__ = [str(folder)]


#: Name of the ``sys`` attribute through which a new instance meets the FMU's binary shim:
#: a dict thread id -> weak reference to the instance created last in that thread (the
#: shim takes it right after pythonfmu's ``fmi2Instantiate``/``fmi2Reset`` returns in the
#: same thread, see fmu_src/shim/fmi2_shim.c, "Direct value access").
FAST_IO_REGISTRY = "_cueing_fmi2_fast_io"

#: Capacity of an instance's output buffers (Real; Integer and Boolean): more outputs are
#: refused at registration.
_REAL_OUTPUT_CAPACITY = 256
_INT_OUTPUT_CAPACITY = 64

#: Kinds of an entry of the direct-access table (:meth:`CueingSlave._fmi2_fast_table`).
_FAST_REAL_OUT, _FAST_REAL_IN, _FAST_INTEGER, _FAST_BOOLEAN = 1, 2, 3, 4

#: Environment variable: "0" at instantiation switches the direct doStep off for that
#: instance (fmi2DoStep then always runs the slave's Python do_step; the direct value
#: access stays on unless CUEING_FMU_FAST_IO=0, which switches both off).
DIRECT_STEP_ENV = "CUEING_FMU_DIRECT_STEP"

#: Rows of the direct step's publish program (cueing/kernels/_ckernels.c, direct_commit):
#: copy doubles, int64 -> int32, int64 -> int32 0/1, any of bytes (numpy bool) -> int32 0/1.
_PUB_COPY, _PUB_INT, _PUB_BOOL, _PUB_ANY = 1, 2, 3, 4


def direct_address(
    array: Any, size: int | None, dtype: Any = None, writable: bool = False
) -> int | None:
    """Address of a C-contiguous numpy array of ``size`` items (any size if None) of
    ``dtype`` (float64 if None; writable if asked), for a direct step's context; None if
    it is not one."""
    import numpy as np

    want = np.float64 if dtype is None else dtype
    if not (
        isinstance(array, np.ndarray)
        and array.dtype == want
        and array.flags.c_contiguous
        and (array.flags.writeable or not writable)
        and (size is None or array.size == size)
    ):
        return None
    return int(array.ctypes.data)


class Cell:
    """A scalar attribute of a slave kept in element ``index`` of its numpy array attribute
    ``array`` (int64 for ``kind`` int or bool, float64 for float), so that a direct step
    (compiled, no Python) can update it in place; the array is what the FMU state saves
    (restored in place: the array object never changes). Read and written through a cached
    memoryview of the array (``_cell_views``): a numpy scalar per access cost ~1 us, which
    the clock's three accesses per sample would pay in every Python step."""

    def __init__(self, array: str, index: int, kind: type) -> None:
        self.array, self.index, self.kind = array, index, kind
        self.store = float if kind is float else int

    def _view(self, obj: Any) -> Any:
        views = obj.__dict__["_cell_views"]
        view = views.get(self.array)
        if view is None:
            view = views[self.array] = memoryview(obj.__dict__[self.array])
        return view

    def __get__(self, obj: Any, owner: Any = None) -> Any:
        if obj is None:
            return self
        value = self._view(obj)[self.index]
        return bool(value) if self.kind is bool else value

    def __set__(self, obj: Any, value: Any) -> None:
        self._view(obj)[self.index] = self.store(value)


class _SlaveType(type(Fmi2Slave)):  # type: ignore[misc]
    """Metaclass of :class:`CueingSlave`: once a subclass's ``__init__`` has registered
    every variable, the output buffers are filled and the instance is offered to the shim."""

    def __call__(cls, *args: Any, **kwargs: Any) -> Any:
        obj = super().__call__(*args, **kwargs)
        obj._variables_registered()
        return obj


class CueingSlave(Fmi2Slave, metaclass=_SlaveType):
    """Base class of our slaves: units, validation, whole-state save/restore.

    Output values live in two preallocated buffers (``_y``: Real; ``_yi``: Integer and
    Boolean as 0/1), filled by :meth:`_publish` from the registered getters at the end of
    every call that can change them (construction, ``fmi2ExitInitializationMode``,
    ``fmi2DoStep``, ``fmi2SetFMUstate``); every FMI read of an output reads these buffers,
    and inputs are written straight into their numpy stores. That is what lets the FMU's
    binary shim serve ``fmi2GetReal``/``fmi2GetInteger``/``fmi2GetBoolean`` of outputs and
    inputs and ``fmi2SetReal`` of inputs from C, without entering Python
    (:meth:`_fmi2_fast_table`); both paths read and write the same memory.
    """

    author = "cueing toolkit"
    license = "MIT"
    version = "0.1.0"
    log_categories: ClassVar[dict[str, str]] = {
        "logStatusWarning": "Messages with fmi2Warning status.",
        "logStatusDiscard": "Messages with fmi2Discard status.",
        "logStatusError": "Messages with fmi2Error status (bad parameters, exceptions).",
        "logStatusFatal": "Messages with fmi2Fatal status.",
        PARAMETER_ERROR_CATEGORY: "A parameter outside its allowed range (status fmi2Error).",
        FAULT_WARNING_CATEGORY: "A fault mode entered; the call was computed in full "
        "(status fmi2Warning).",
        STATE_ERROR_CATEGORY: "A saved FMU state refused (status fmi2Error).",
        "logAll": "All messages.",
    }
    #: Attributes that are FMI plumbing, not model state (never saved in FMU state).
    _NOT_STATE: ClassVar[frozenset[str]] = frozenset(
        {"vars", "log_queue", "instance_name", "resources", "visible", "guid", "_units"}
        | {"_in_blocks", "_out_blocks", "_get_plans", "_set_plans", "_input_stores"}
        | {"_y", "_yi", "_n_y", "_n_yi", "_pub_vectors", "_pub_reals", "_pub_ints"}
        | {"_pub_paths", "_pub_parts", "_pub_cells"}
        | {"_fast_entries", "_y_source", "_step_cache"}
        | {"_direct_ctx", "_direct_program", "_direct_on", "_cell_views"}
    )
    #: Name of the compiled direct step of this FMU (cueing/kernels/_ckernels.c,
    #: ``direct_step_address``), or None: every doStep runs :meth:`do_step` in Python.
    _DIRECT_STEP: ClassVar[str | None] = None

    def __init__(self, **kwargs: Any) -> None:
        self._cell_views: dict[str, Any] = {}  # see Cell
        super().__init__(**kwargs)
        _rebase_library(getattr(self, "resources", None))
        self._units: dict[int, str] = {}
        self._input_stores: list[Any] = []  # arrays the host's inputs write into
        # vector variables: value reference -> (array or array source, index); get_real and
        # set_real move each run of consecutive entries of one vector with one slice
        self._in_blocks: dict[int, tuple[Any, int]] = {}
        self._out_blocks: dict[int, tuple[Callable[[], Any], int]] = {}
        self._get_plans: dict[tuple[int, ...], Callable[[], list[float]]] = {}
        self._set_plans: dict[tuple[int, ...], Callable[[Sequence[float]], None]] = {}
        import numpy as np

        # output buffers (see the class docstring) and what fills them
        self._y = np.zeros(_REAL_OUTPUT_CAPACITY)
        self._yi = np.zeros(_INT_OUTPUT_CAPACITY, dtype=np.int32)
        self._n_y = 0
        self._n_yi = 0
        self._y_source: Callable[[], Any] = lambda: self._y
        self._pub_vectors: list[tuple[int, int, Callable[[], Any]]] = []
        self._pub_paths: list[tuple[int, int, Callable[[Any], Any]]] = []
        self._pub_parts: list[tuple[int, int, Callable[[Any], Any], Any]] = []
        self._pub_reals: list[tuple[int, Callable[[], float]]] = []
        self._pub_ints: list[tuple[int, Callable[[], Any]]] = []
        self._pub_cells: list[tuple[int, str, Any, int]] = []  # Integer/Boolean from cells
        # (value reference, kind, array, index) of every variable the shim may serve
        self._fast_entries: list[tuple[int, int, Any, int]] = []
        self._step_cache: tuple[float, float, int] = (math.nan, math.nan, 0)
        self.params: dict[str, Any] = {}
        self.dt = 0.001
        self.start_time = 0.0
        self.time = 0.0  # = start_time + n_steps * dt (integer sample count, not summed h)
        self.n_steps = 0
        # the same two in arrays, which a direct step advances: while the direct step is
        # on, these are the truth (copied to the attributes when Python runs, see
        # _clock_in/_clock_out; plain attributes keep the Python path's cost)
        self._clock_n = np.zeros(1, dtype=np.int64)
        self._clock_t = np.zeros(1)
        # the direct doStep's context (see _direct_arm) and its publish program
        self._direct_ctx = np.zeros(48, dtype=np.uint64)
        self._direct_program = np.zeros((0, 4), dtype=np.uint64)
        self._direct_on = False
        self.initialised = False
        self.add_parameter(
            "dt", "s", "Internal sample time; the communication step must be a multiple", 0.001
        )

    # ------------------------------------------------------------------ variables
    def add_real(
        self,
        name: str,
        causality: Fmi2Causality,
        unit: str,
        description: str,
        getter: Callable[[], float],
        setter: Callable[[float], None] | None = None,
        variability: Fmi2Variability | None = None,
    ) -> None:
        """Register a Real variable with its SI unit and description."""
        if unit not in UNITS:
            raise KeyError(f"unit {unit!r} of {name!r} is not declared in UNITS")
        initial = None
        if causality == Fmi2Causality.parameter:
            variability = variability or Fmi2Variability.fixed
        elif causality == Fmi2Causality.output:
            initial = Fmi2Initial.calculated
            k = self._real_slots(1)
            self._pub_reals.append((k, getter))
            getter = self._buffer_getter(k)
        var = Real(
            name,
            causality=causality,
            description=description,
            variability=variability,
            initial=initial,
            getter=getter,
            setter=setter,
        )
        self.register_variable(var)
        self._units[var.value_reference] = unit
        if causality == Fmi2Causality.output:
            self._out_blocks[var.value_reference] = (self._y_source, k)
            self._fast_entries.append((var.value_reference, _FAST_REAL_OUT, self._y, k))

    def _real_slots(self, n: int) -> int:
        """Reserve ``n`` consecutive entries of the Real output buffer; the first index."""
        first = self._n_y
        if first + n > self._y.size:
            raise ValueError(f"more than {self._y.size} Real outputs")
        self._n_y += n
        return first

    def _buffer_getter(self, k: int) -> Callable[[], float]:
        y = self._y
        return lambda: float(y[k])

    def add_parameter(self, name: str, unit: str, description: str, default: float) -> None:
        """Register a fixed Real parameter stored in ``self.params[name]``."""
        self.params[name] = float(default)
        self.add_real(
            name,
            Fmi2Causality.parameter,
            unit,
            description,
            getter=lambda: self.params[name],
            setter=lambda v: self.params.__setitem__(name, float(v)),
        )

    def add_int_parameter(self, name: str, description: str, default: int) -> None:
        self.params[name] = int(default)
        self.register_variable(
            Integer(
                name,
                causality=Fmi2Causality.parameter,
                variability=Fmi2Variability.fixed,
                description=description,
                getter=lambda: self.params[name],
                setter=lambda v: self.params.__setitem__(name, int(v)),
            )
        )

    def add_bool_parameter(self, name: str, description: str, default: bool) -> None:
        self.params[name] = bool(default)
        self.register_variable(
            Boolean(
                name,
                causality=Fmi2Causality.parameter,
                variability=Fmi2Variability.fixed,
                description=description,
                getter=lambda: self.params[name],
                setter=lambda v: self.params.__setitem__(name, bool(v)),
            )
        )

    def add_string_parameter(self, name: str, description: str, default: str) -> None:
        self.params[name] = str(default)
        self.register_variable(
            String(
                name,
                causality=Fmi2Causality.parameter,
                variability=Fmi2Variability.fixed,
                description=description,
                getter=lambda: self.params[name],
                setter=lambda v: self.params.__setitem__(name, str(v)),
            )
        )

    def add_bool_output(
        self, name: str, description: str, getter: Callable[[], bool] | tuple[str, int | str]
    ) -> None:
        """Register a Boolean output read from ``getter()``, or, when ``getter`` is
        ``(a, i)``, from element ``i`` of the int64 array at the dotted attribute path ``a``
        (True where non-zero; ``i = "any"``: a numpy bool array, True if any element is)."""
        yi, k = self._yi, self._int_slot(getter, _PUB_BOOL)
        self.register_variable(
            Boolean(
                name,
                causality=Fmi2Causality.output,
                variability=Fmi2Variability.discrete,
                initial=Fmi2Initial.calculated,
                description=description,
                getter=lambda: bool(yi[k]),
            )
        )
        self._fast_entries.append((self._last_reference(), _FAST_BOOLEAN, yi, k))

    def add_int_output(
        self, name: str, description: str, getter: Callable[[], int] | tuple[str, int]
    ) -> None:
        """Register an Integer output read from ``getter()``, or from element ``i`` of the
        int64 array at the dotted attribute path ``a`` when ``getter`` is ``(a, i)``."""
        yi, k = self._yi, self._int_slot(getter, _PUB_INT)
        self.register_variable(
            Integer(
                name,
                causality=Fmi2Causality.output,
                variability=Fmi2Variability.discrete,
                initial=Fmi2Initial.calculated,
                description=description,
                getter=lambda: int(yi[k]),
            )
        )
        self._fast_entries.append((self._last_reference(), _FAST_INTEGER, yi, k))

    def _int_slot(self, getter: Callable[[], Any] | tuple[str, Any], kind: int) -> int:
        """Reserve one entry of the Integer/Boolean output buffer, filled from ``getter``
        (a cell ``(array attribute, index)`` is also listed for the direct step)."""
        k = self._n_yi
        if k >= self._yi.size:
            raise ValueError(f"more than {self._yi.size} Integer and Boolean outputs")
        self._n_yi += 1
        if isinstance(getter, tuple):
            import operator

            attr, index = getter
            array = operator.attrgetter(attr)
            if index == "any":
                kind = _PUB_ANY
                getter = lambda: array(self).any()  # noqa: E731
            elif kind == _PUB_BOOL:
                getter = lambda: array(self)[index] != 0  # noqa: E731
            else:
                getter = lambda: array(self)[index]  # noqa: E731
            self._pub_cells.append((k, attr, index, kind))
        self._pub_ints.append((k, getter))
        return k

    def add_vector_inputs(
        self, names: Sequence[str], store: Any, unit: str | Sequence[str], description: str
    ) -> None:
        """Register inputs that write into the numpy array ``store`` (one per element)."""
        units = [unit] * len(names) if isinstance(unit, str) else list(unit)
        self._input_stores.append(store)
        for i, name in enumerate(names):
            self.add_real(
                name,
                Fmi2Causality.input,
                units[i],
                f"{description} ({name.rsplit('.', 1)[-1]})",
                getter=lambda i=i: float(store[i]),
                setter=lambda v, i=i: store.__setitem__(i, v),
            )
            self._in_blocks[self._last_reference()] = (store, i)
            self._fast_entries.append((self._last_reference(), _FAST_REAL_IN, store, i))

    def add_scalar_input(self, name: str, store: Any, unit: str, description: str) -> None:
        """Register one Real input written into the one-element numpy array ``store``
        (``description`` as given; read the value as ``store[0]``)."""
        if getattr(store, "shape", None) != (1,):
            raise ValueError(f"{name}: the store of a scalar input is a one-element array")
        self._input_stores.append(store)
        self.add_real(
            name,
            Fmi2Causality.input,
            unit,
            description,
            getter=lambda: float(store[0]),
            setter=lambda v: store.__setitem__(0, v),
        )
        self._in_blocks[self._last_reference()] = (store, 0)
        self._fast_entries.append((self._last_reference(), _FAST_REAL_IN, store, 0))

    def add_vector_outputs(
        self,
        names: Sequence[str],
        source: Callable[[], Any] | str,
        unit: str | Sequence[str],
        description: str | Sequence[str],
        index: Any = None,
    ) -> None:
        """Register outputs read from element ``i`` of the array ``source()`` (a list of
        descriptions: one per output, as given; one string: suffixed with the name's last
        part).

        ``source`` may also be the dotted path of an attribute of the slave holding the
        array (e.g. ``"model.pose"``), and ``index`` (a slice or an integer) then picks
        the part of that array: read by ``operator.attrgetter`` at every publish, without
        a Python call (the cheaper form for outputs published every step)."""
        units = [unit] * len(names) if isinstance(unit, str) else list(unit)
        first = self._n_y
        if isinstance(source, str):
            import operator

            path, part = operator.attrgetter(source), index
            if part is None:
                self._pub_paths.append((first, first + len(names), path))
                source = lambda: path(self)  # noqa: E731
            else:
                self._pub_parts.append((first, first + len(names), path, part))
                source = lambda: path(self)[part]  # noqa: E731
        else:
            if index is not None:
                raise ValueError(f"{names[0]}: index is for a source given as a path")
            self._pub_vectors.append((first, first + len(names), source))
        vector = source
        for i, name in enumerate(names):
            # add_real reserves entry first + i of the buffer; one publisher for the vector
            self.add_real(
                name,
                Fmi2Causality.output,
                units[i],
                description[i]
                if not isinstance(description, str)
                else f"{description} ({name.rsplit('.', 1)[-1]})",
                getter=lambda i=i: float(vector()[i]),
            )
            self._pub_reals.pop()

    def _variables_registered(self) -> None:
        """After the subclass's ``__init__``: fill the output buffers and offer the
        instance to the shim (:data:`FAST_IO_REGISTRY`)."""
        import threading
        import weakref

        self._publish()
        registry = sys.__dict__.setdefault(FAST_IO_REGISTRY, {})
        registry[threading.get_ident()] = weakref.ref(self)

    def _publish(self) -> None:
        """Fill the output buffers from the registered getters (the state is what it is
        now: called at the end of every call that changes it)."""
        y = self._y
        for first, stop, path in self._pub_paths:
            y[first:stop] = path(self)
        for first, stop, path, part in self._pub_parts:
            y[first:stop] = path(self)[part]
        for first, stop, source in self._pub_vectors:
            y[first:stop] = source()
        for k, getter in self._pub_reals:
            y[k] = getter()
        yi = self._yi
        for k, getter in self._pub_ints:
            yi[k] = getter()

    def _fmi2_fast_table(self) -> tuple[bytes, tuple[Any, ...]]:
        """The variables the shim may read or write in memory, for fmu_src/shim/fmi2_shim.c:
        a little-endian uint32 count, then per variable uint32 value reference, uint32 kind
        (1 Real output, 2 Real input: read and write, 3 Integer output, 4 Boolean output as
        int32 0/1) and uint64 address; and the arrays holding them (the shim keeps a
        reference to each while it uses the addresses). Only float64/int32 C-contiguous
        arrays that own their memory or are views of one that does are listed."""
        import struct

        import numpy as np

        rows = []
        keep: dict[int, Any] = {}
        for vr, kind, array, index in self._fast_entries:
            dtype = np.int32 if kind in (_FAST_INTEGER, _FAST_BOOLEAN) else np.float64
            if not (
                isinstance(array, np.ndarray)
                and array.dtype == dtype
                and array.ndim == 1
                and array.flags.c_contiguous
                and array.flags.writeable
                and 0 <= index < array.size
            ):
                continue
            rows.append(struct.pack("<IIQ", vr, kind, array.ctypes.data + index * array.itemsize))
            keep[id(array)] = array
        step = b""
        address = self._direct_step_address()
        if address:
            # the shim calls the compiled step with this context (see _direct_arm)
            self._direct_on = True
            keep[id(self._direct_ctx)] = self._direct_ctx
            step = struct.pack("<QQ", address, self._direct_ctx.ctypes.data)
        return struct.pack("<I", len(rows)) + b"".join(rows), tuple(keep.values()), step

    # ------------------------------------------------------------------ direct doStep
    # The shim's fmi2DoStep first calls the compiled direct step of the slave (if it has
    # one, cueing/kernels/_ckernels.c, "direct steps") with _direct_ctx; that step does the
    # doStep only when the context is armed, for a step of one internal sample, and for a sample
    # that needs no Python (else it changes nothing and pythonfmu's doStep runs). The
    # policy lives here: a Python doStep arms the context for the next step only when it
    # was one internal sample, the slave's own check passes (_direct_addresses) and every
    # output can be published from memory; anything done in Python that can change the
    # model (initialisation, fmi2SetFMUstate, a Python set of any variable, a new
    # experiment) disarms it first, so the first step after it always runs in Python.
    def _direct_step_address(self) -> int:
        """The compiled direct step's address in this FMU's own kernels (the vendored
        library, :data:`_LIBRARY_PACKAGE`); 0: none, switched off, or not available."""
        if self._DIRECT_STEP is None or os.environ.get(DIRECT_STEP_ENV, "").strip() == "0":
            return 0
        try:
            kernels = importlib.import_module(f"{_LIBRARY_PACKAGE}.kernels")
            if kernels.BACKEND != "c":  # the Python path would run the numpy reference
                return 0
            compiled = importlib.import_module(f"{_LIBRARY_PACKAGE}.kernels._ckernels")
            return int(compiled.direct_step_address(self._DIRECT_STEP))
        except (ImportError, AttributeError, ValueError):
            return 0  # the Python doStep serves every step

    def _direct_disarm(self) -> None:
        self._direct_ctx[0] = 0

    def _clock_in(self) -> None:
        """The clock from its arrays (a direct step may have advanced it)."""
        self.n_steps = int(self._clock_n[0])
        self.time = float(self._clock_t[0])

    def _clock_out(self) -> None:
        self._clock_n[0] = self.n_steps
        self._clock_t[0] = self.time

    def _direct_addresses(self) -> Sequence[int | None] | None:
        """The words [8...] of the direct step's context (addresses of the arrays it works
        on), or None when the next step must run in Python. Called after every Python
        doStep while the direct step is on."""
        return None

    def _direct_publish_program(self) -> Any:
        """:meth:`_publish` as rows (kind, destination, source, count) for the direct
        step, or None if an output has a Python getter."""
        import numpy as np

        if self._pub_vectors or self._pub_reals or len(self._pub_cells) != len(self._pub_ints):
            return None
        rows = self._direct_publish_rows()
        return None if rows is None else np.array(rows, dtype=np.uint64).reshape(-1, 4)

    def _direct_publish_rows(self) -> list[tuple[int, int, int, int]] | None:
        """The rows of :meth:`_direct_publish_program` for the outputs published from
        attribute paths and cells (None if one is not in the expected form)."""
        import numpy as np

        rows = []
        y0, yi0 = self._y.ctypes.data, self._yi.ctypes.data
        for first, stop, path in self._pub_paths:
            source = direct_address(path(self), stop - first)
            if source is None:
                return None
            rows.append((_PUB_COPY, y0 + 8 * first, source, stop - first))
        for first, stop, path, part in self._pub_parts:
            if not isinstance(part, (int, slice)):
                return None
            whole = path(self)
            view = whole[part]
            if not (isinstance(whole, np.ndarray) and np.shares_memory(whole, view)):
                return None
            source = direct_address(view, stop - first)
            if source is None:
                return None
            rows.append((_PUB_COPY, y0 + 8 * first, source, stop - first))
        import operator

        for k, attr, index, kind in self._pub_cells:
            cells = operator.attrgetter(attr)(self)
            if kind == _PUB_ANY:
                source = direct_address(cells, None, np.bool_)
                if source is None:
                    return None
                rows.append((kind, yi0 + 4 * k, source, cells.size))
                continue
            source = direct_address(cells, None, np.int64)
            if source is None or not 0 <= index < cells.size:
                return None
            rows.append((kind, yi0 + 4 * k, source + 8 * index, 1))
        return rows

    def _direct_arm(self, n: int) -> None:
        """After a Python doStep of ``n`` internal samples: arm the direct step for the
        next steps of one internal sample (the compiled step tests the step size as
        :meth:`do_step` does), if the slave allows it."""
        import numpy as np

        ctx = self._direct_ctx
        ctx[0] = 0
        if n != 1:
            return
        words = self._direct_addresses()
        if words is None or None in words or 8 + len(words) > ctx.size:
            return
        program = self._direct_publish_program()
        if program is None:
            return
        self._direct_program = program  # kept alive with the slave
        ctx[1] = 0
        ctx[2:4] = np.array([self.start_time, self.dt], dtype=np.float64).view(np.uint64)
        ctx[4] = self._clock_n.ctypes.data
        ctx[5] = self._clock_t.ctypes.data
        ctx[6] = program.ctypes.data if program.size else 0
        ctx[7] = program.shape[0]
        ctx[8 : 8 + len(words)] = words
        ctx[0] = 1

    def _last_reference(self) -> int:
        """Value reference of the variable registered last."""
        return next(reversed(self.vars))

    # ------------------------------------------------------------------ validation
    def require(self, name: str, ok: bool, expected: str) -> None:
        """Raise :class:`ParameterError` naming ``name``, its value and the allowed range."""
        if not ok:
            raise ParameterError(
                f"parameter {name}: got {_number(self.params.get(name))}, expected {expected}"
            )

    def require_choice(self, name: str, choices: Sequence[str]) -> None:
        """Raise :class:`ParameterError` unless the String parameter ``name`` is one of
        ``choices``; the message names the closest choices."""
        value = self.params[name]
        if value in choices:
            return
        near = _messages().closest(str(value), choices)
        hint = f"; did you mean {' or '.join(map(repr, near))}?" if near else ""
        raise ParameterError(
            f"parameter {name}: got {value!r}, expected one of {list(choices)}{hint}"
        )

    def report_fault(self, message: str) -> None:
        """Log ``message`` (status fmi2Warning) and make the current call return fmi2Warning.

        For a slave entering a fault mode in :meth:`sample`: the call (``doStep``, or
        ``exitInitializationMode`` when the fault is there at initialisation) is computed
        in full: the outputs are the fault response at the end of the step, and every host
        steps on (FMI 2.0: a problem the FMU handled while computing the whole step is
        fmi2Warning with a logged message; fmi2Discard would tell the host the step was
        not completed, and most hosts end the simulation on it). pythonfmu 0.7 returns
        only fmi2OK from Python: the message's category :data:`FAULT_WARNING_CATEGORY`
        tells the FMU's binary shim to return fmi2Warning (a host that loads pythonfmu's
        binary without the shim, e.g. on win64, gets fmi2OK and the logged warning).
        Call it once per fault, not per sample.
        """
        self.log(
            f"{self.instance_name}: t={_number(self.time)} s: {message}",
            Fmi2Status.warning,
            FAULT_WARNING_CATEGORY,
        )

    def require_positive(self, *names: str) -> None:
        for name in names:
            value = self.params[name]
            self.require(name, math.isfinite(value) and value > 0.0, "a finite value > 0")

    def require_non_negative(self, *names: str) -> None:
        for name in names:
            value = self.params[name]
            self.require(name, math.isfinite(value) and value >= 0.0, "a finite value >= 0")

    # ------------------------------------------------------------------ FMI calls
    # Every FMI call into a slave logs an exception with its traceback (and balances
    # pythonfmu's reference counts, see _balance_pythonfmu_refcounts) before pythonfmu
    # turns it into fmi2Fatal: a bad call from the host (e.g. an unknown value reference)
    # does not crash the host later.
    def _guarded(self, where: str, call: Callable[..., Any], *args: Any) -> Any:
        try:
            return call(*args)
        except Exception:
            self._log_exception(where)
            raise

    def _check_references(self, vrs: Sequence[int]) -> None:
        unknown = [int(vr) for vr in vrs if vr not in self.vars]
        if unknown:
            raise KeyError(
                f"value reference(s) {unknown} are not variables of this FMU "
                f"(valid: 0..{max(self.vars)}, see its modelDescription)"
            )

    def _get(self, where: str, getter: Callable[[list[int]], list[Any]], vrs: list[int]) -> Any:
        def call() -> list[Any]:
            self._check_references(vrs)
            return getter(vrs)

        return self._guarded(where, call)

    def _set(
        self,
        where: str,
        setter: Callable[[list[int], list[Any]], None],
        vrs: list[int],
        values: list[Any],
    ) -> None:
        def call() -> None:
            self._direct_disarm()
            self._check_references(vrs)
            setter(vrs, values)

        self._guarded(where, call)

    # fmi2GetReal / fmi2SetReal: a plan per list of value references (made and checked
    # once, cached), which moves each run of consecutive entries of one vector variable
    # with one slice instead of a Python call per scalar (measured: the per-variable path
    # was the largest per-step cost of the Platform FMU once the arithmetic was compiled).
    def _real_plan_groups(self, vrs: tuple[int, ...], blocks: dict[int, Any]) -> list[list[Any]]:
        self._check_references(list(vrs))
        groups: list[list[Any]] = []  # [vector or None, scalar var, first, stop, position]
        for pos, vr in enumerate(vrs):
            var = self.vars[vr]
            if not isinstance(var, Real):
                raise TypeError(f"Variable with valueReference={vr} is not of type Real!")
            block = blocks.get(vr)
            last = groups[-1] if groups else None
            if (
                block is not None
                and last is not None
                and last[0] is block[0]
                and last[3] == block[1]
            ):
                last[3] += 1
                continue
            if block is None:
                groups.append([None, var, 0, 0, pos])
            else:
                groups.append([block[0], None, block[1], block[1] + 1, pos])
        return groups

    def _make_get_plan(self, vrs: tuple[int, ...]) -> Callable[[], list[float]]:
        groups = [tuple(g[:4]) for g in self._real_plan_groups(vrs, self._out_blocks)]

        def generic() -> list[float]:
            out: list[float] = []
            for source, var, first, stop in groups:
                if source is None:
                    out.append(float(var.getter()))
                else:
                    out.extend(float(x) for x in source()[first:stop])
            return out

        def plan() -> list[float]:
            out: list[float] = []
            try:
                for source, var, first, stop in groups:
                    if source is None:
                        out.append(float(var.getter()))
                    else:
                        out += source()[first:stop].tolist()  # numpy arrays (the rule)
            except AttributeError:  # a source that is not a numpy array
                return generic()
            return out

        self._get_plans[vrs] = plan
        return plan

    def _make_set_plan(self, vrs: tuple[int, ...]) -> Callable[[Sequence[float]], None]:
        groups = [tuple(g) for g in self._real_plan_groups(vrs, self._in_blocks)]

        def plan(values: Sequence[float]) -> None:
            for store, var, first, stop, pos in groups:
                if store is None:
                    if pos < len(values):
                        var.setter(values[pos])
                else:
                    chunk = values[pos : pos + stop - first]
                    store[first : first + len(chunk)] = chunk

        self._set_plans[vrs] = plan
        return plan

    def get_real(self, vrs: list[int]) -> list[float]:
        key = tuple(vrs)
        plan = self._get_plans.get(key)
        try:
            return (plan or self._make_get_plan(key))()
        except Exception:
            self._log_exception("fmi2GetReal")
            raise

    def get_integer(self, vrs: list[int]) -> list[int]:
        return self._get("fmi2GetInteger", super().get_integer, vrs)

    def get_boolean(self, vrs: list[int]) -> list[bool]:
        return self._get("fmi2GetBoolean", super().get_boolean, vrs)

    def get_string(self, vrs: list[int]) -> list[str]:
        return self._get("fmi2GetString", super().get_string, vrs)

    def set_real(self, vrs: list[int], values: list[float]) -> None:
        self._direct_ctx[0] = 0  # a parameter may change: the next step runs in Python
        key = tuple(vrs)
        plan = self._set_plans.get(key)
        try:
            (plan or self._make_set_plan(key))(values)
        except Exception:
            self._log_exception("fmi2SetReal")
            raise

    def set_integer(self, vrs: list[int], values: list[int]) -> None:
        self._set("fmi2SetInteger", super().set_integer, vrs, values)

    def set_boolean(self, vrs: list[int], values: list[bool]) -> None:
        self._set("fmi2SetBoolean", super().set_boolean, vrs, values)

    def set_string(self, vrs: list[int], values: list[str]) -> None:
        self._set("fmi2SetString", super().set_string, vrs, values)

    def enter_initialization_mode(self) -> None:
        self._guarded("fmi2EnterInitializationMode", super().enter_initialization_mode)

    def terminate(self) -> None:
        self._direct_disarm()
        self._guarded("fmi2Terminate", super().terminate)

    def setup_experiment(
        self, start_time: float, stop_time: float | None = None, tolerance: float | None = None
    ) -> None:
        def call() -> None:
            self._direct_disarm()
            self.start_time = float(start_time)
            self.time = self.start_time
            self._clock_out()

        self._guarded("fmi2SetupExperiment", call)

    def exit_initialization_mode(self) -> None:
        self._direct_disarm()
        try:
            self.require_positive("dt")
            self.dt = self.params["dt"]
            self.initialise()
            self.initialised = True
            self._publish()
        except ParameterError as exc:
            self.log(
                f"{self.instance_name}: {_messages().plain_numbers(str(exc))}",
                Fmi2Status.error,
                PARAMETER_ERROR_CATEGORY,
            )
            _balance_pythonfmu_refcounts(self)
            raise
        except Exception:
            self.log(
                f"{self.instance_name}: exception during initialisation:\n"
                + traceback.format_exc(),
                Fmi2Status.error,
            )
            _balance_pythonfmu_refcounts(self)
            raise

    def do_step(self, current_time: float, step_size: float) -> bool:
        try:
            if self._direct_on:
                self._direct_ctx[0] = 0
                self._clock_in()
            last_step, last_dt, n = self._step_cache
            if step_size != last_step or self.dt != last_dt:
                n = round(step_size / self.dt)
                if n < 1 or not math.isclose(n * self.dt, step_size, rel_tol=1e-9, abs_tol=1e-12):
                    self.log(
                        f"{self.instance_name}: communication step {step_size!r} s is not a "
                        f"positive integer multiple of the internal sample time "
                        f"dt={self.dt!r} s",
                        Fmi2Status.error,
                    )
                    return False
                self._step_cache = (step_size, self.dt, n)
            for _ in range(n):
                self.n_steps += 1
                # From the sample count, not the master's time: results do not depend on
                # how a master represents or accumulates its communication points.
                self.time = self.start_time + self.n_steps * self.dt
                self.sample()
            self._publish()
            if self._direct_on:
                self._clock_out()
                try:
                    self._direct_arm(n)
                except Exception:  # the step is done: its next one runs in Python
                    self._direct_disarm()
            return True
        except Exception:
            if self._direct_on:  # the clock as far as the samples went, as without it
                self._clock_out()
            self.log(
                f"{self.instance_name}: exception in doStep at t={current_time!r} s:\n"
                + traceback.format_exc(),
                Fmi2Status.error,
            )
            _balance_pythonfmu_refcounts(self)
            raise

    # ------------------------------------------------------------------ to override
    def initialise(self) -> None:
        """Validate parameters and build the library objects (raise ParameterError)."""

    def sample(self) -> None:
        """Advance the model by one internal sample ``self.dt``."""
        raise NotImplementedError

    # ------------------------------------------------------------------ FMU state
    # Saved state (docs/fmu-vendor.md, "Saved FMU state"): the slave's attributes pickled
    # with _StatePickler behind a header (format, version, model, build, size, sha256).
    # Loading checks the header, reads with cueing.state_format (data only, no code) and
    # checks the content against this instance before anything is changed; a refused
    # state is fmi2Error with the reason logged, and the instance is left as it was.
    def _get_fmu_state(self) -> dict[str, Any]:
        try:
            if self._direct_on:
                self._clock_in()  # a direct step may have advanced the arrays
            else:
                self._clock_out()  # the attributes are the clock: the arrays follow
            state = {k: v for k, v in self.__dict__.items() if k not in self._NOT_STATE}
            payload = _STATE.dump_state(state)
            _STATE.schema_of(state, _SCHEMAS.setdefault(type(self).__name__, {}))
            return {"header": _state_header(type(self).__name__, payload), "payload": payload}
        except Exception:
            self._log_exception("fmi2GetFMUstate")
            raise

    @staticmethod
    def _fmu_state_to_bytes(state: Any) -> bytes:
        return _state_to_bytes(state)

    @staticmethod
    def _fmu_state_from_bytes(state: bytes) -> Any:
        return _state_from_bytes(state)

    def _checked_state(self, state: Any) -> dict[str, Any]:
        """The attributes a saved state holds, after every check (raise StateError)."""
        import hashlib

        if not isinstance(state, dict):
            raise StateError("not a saved state of this FMU")
        if "refused" in state:
            raise StateError(str(state["refused"]))
        header, payload = state.get("header"), state.get("payload")
        if not isinstance(header, dict) or not isinstance(payload, bytes):
            raise StateError("not a saved state of this FMU")
        if header.get("format") != STATE_FORMAT:
            raise StateError(f"format {header.get('format')!r}, expected {STATE_FORMAT!r}")
        if header.get("version") != STATE_VERSION:
            raise StateError(
                f"format version {header.get('version')!r}, this FMU reads {STATE_VERSION}"
            )
        model = type(self).__name__
        if header.get("model") != model:
            raise StateError(f"a state of the {header.get('model')!r} FMU, this is {model!r}")
        if header.get("build") != _BUILD:
            raise StateError(
                f"a state of FMU build {header.get('build')!r}, this is build {_BUILD!r} "
                "(a state restores only into the FMU file that saved it)"
            )
        if header.get("size") != len(payload):
            raise StateError(
                f"{len(payload)} bytes of data, the header says {header.get('size')!r} "
                "(truncated or extended)"
            )
        if header.get("sha256") != hashlib.sha256(payload).hexdigest():
            raise StateError("its data does not match the header's SHA-256 (corrupted)")
        restored = _STATE.load_state(payload)
        self._check_state_content(restored)
        return restored

    def _check_state_content(self, restored: Any) -> None:
        """Same attributes as this instance; the arrays and the parameter table the FMU
        variables are bound to keep their shapes, dtypes and names; numbers finite (NaN
        only in the input buffers, which the host overwrites; an infinity only as a
        scalar, e.g. a "never" time)."""
        import numpy as np

        if not isinstance(restored, dict):
            raise StateError(f"holds a {type(restored).__name__}, expected the attribute table")
        expected = {k for k in self.__dict__ if k not in self._NOT_STATE}
        if set(restored) != expected:
            missing, extra = sorted(expected - set(restored)), sorted(set(restored) - expected)
            raise StateError(f"other attributes than this FMU's: missing {missing}, extra {extra}")
        stores = {id(a) for a in self._input_stores}
        schema = _SCHEMAS.setdefault(type(self).__name__, {})
        current_state = {k: v for k, v in self.__dict__.items() if k not in self._NOT_STATE}
        _STATE.schema_of(current_state, schema)
        for key, value in restored.items():
            current = self.__dict__[key]
            if isinstance(current, np.ndarray) and not (
                isinstance(value, np.ndarray)
                and value.shape == current.shape
                and value.dtype == current.dtype
            ):
                raise StateError(f"{key}: expected an array {current.dtype}{current.shape}")
            if key == "params":
                if not isinstance(value, dict) or set(value) != set(current):
                    raise StateError("params: other parameter names than this FMU's")
                for name, v in value.items():
                    if type(v) is not type(current[name]):
                        raise StateError(
                            f"params[{name!r}]: a {type(v).__name__}, "
                            f"expected a {type(current[name]).__name__}"
                        )
            where = _non_finite(value, allow_nan=id(current) in stores)
            if where is not None:
                raise StateError(f"{key}{where}: a non-finite number")
        # the same parameters: the running instance is the template of every size
        same = restored["params"] == current_state["params"]
        _STATE.check_types(restored, current_state, schema, same_setup=same)

    def _set_fmu_state(self, state: Any) -> None:
        self._direct_disarm()
        try:
            restored = self._checked_state(state)
        except StateError as exc:
            self.log(
                f"{self.instance_name}: fmi2SetFMUstate: state refused, nothing changed: {exc}",
                Fmi2Status.error,
                STATE_ERROR_CATEGORY,
            )
            _balance_pythonfmu_refcounts(self)
            raise
        try:
            # Update in place: the registered getters/setters close over these objects.
            for key, value in restored.items():
                current = self.__dict__.get(key)
                if isinstance(current, dict) and isinstance(value, dict):
                    current.clear()
                    current.update(value)
                elif hasattr(current, "__setitem__") and hasattr(current, "shape"):
                    current[...] = value
                else:
                    setattr(self, key, value)
            self._clock_out()  # the restored attributes are the clock
            self._publish()
        except Exception:
            self._log_exception("fmi2SetFMUstate")
            raise

    def _log_exception(self, where: str) -> None:
        """Log the exception being handled with its traceback (before it reaches pythonfmu)."""
        self.log(
            f"{self.instance_name}: exception in {where}:\n" + traceback.format_exc(),
            Fmi2Status.error,
        )
        _balance_pythonfmu_refcounts(self)

    # ------------------------------------------------------------------ modelDescription
    def to_xml(self, model_options: dict[str, str] | None = None) -> Element:
        root = super().to_xml(model_options or {})
        used = sorted(set(self._units.values()))
        unit_defs = Element("UnitDefinitions")
        for unit in used:
            u = SubElement(unit_defs, "Unit", {"name": unit})
            SubElement(u, "BaseUnit", {k: str(v) for k, v in UNITS[unit].items()})
        # UnitDefinitions comes right after CoSimulation (FMI 2.0 schema order).
        children = list(root)
        pos = next(i for i, c in enumerate(children) if c.tag == "CoSimulation") + 1
        root.insert(pos, unit_defs)

        variables = root.find("ModelVariables")
        assert variables is not None
        for sv in variables:
            vr = int(sv.attrib["valueReference"])
            real = sv.find("Real")
            if real is not None and vr in self._units:
                real.set("unit", self._units[vr])

        structure = root.find("ModelStructure")
        assert structure is not None
        initial_unknowns = SubElement(structure, "InitialUnknowns")
        for index, var in enumerate(self.vars.values(), start=1):
            if var.causality == Fmi2Causality.output:
                SubElement(initial_unknowns, "Unknown", {"index": str(index)})
        return root


# ---------------------------------------------------------------------- variable names
# The names are the public API between FMUs (an output and the input it feeds share it).
def car_specific_force() -> list[str]:
    return [f"car.specific_force.{a}" for a in AXES]


def car_angular_velocity() -> list[str]:
    return [f"car.angular_velocity.{a}" for a in AXES]


def demand(kind: str) -> list[str]:
    """``demand.pose.surge`` ... for kind in pose, velocity, acceleration."""
    return [f"demand.{kind}.{d}" for d in DOF_NAMES]


def dof_units(kind: str) -> list[str]:
    """SI units of the six pose entries (pose), their rates or accelerations."""
    suffix = {"pose": "", "velocity": "/s", "acceleration": "/s2"}[kind]
    return [f"m{suffix}"] * 3 + [f"rad{suffix}"] * 3


def leg(kind: str) -> list[str]:
    """``leg_length_demand[1]`` ... ``[6]`` for kind e.g. length_demand."""
    return [f"leg_{kind}[{i}]" for i in range(1, N_LEGS + 1)]


#: Hexapod geometry and actuator-limit parameters shared by the Hexapod and Platform FMUs
#: (same names in both, so one scenario table sets both): name -> (unit, description).
HEXAPOD_PARAMETERS: dict[str, tuple[str, str]] = {
    "base_radius": ("m", "Radius of the base joint circle"),
    "base_half_angle": ("rad", "Half the angular separation of a base joint pair"),
    "platform_radius": ("m", "Radius of the platform joint circle"),
    "platform_half_angle": ("rad", "Half the angular separation of a platform joint pair"),
    "neutral_height": ("m", "Platform origin above the base origin at the neutral pose"),
    "base_pair_offset": ("rad", "Azimuth of the first base joint pair centre"),
    "platform_joint_z": ("m", "z of the platform joints in the platform frame"),
    "min_length": ("m", "Leg length at full retraction (joint centre to joint centre)"),
    "max_length": ("m", "Leg length at full extension"),
    "max_velocity": ("m/s", "Maximum leg speed"),
    "max_acceleration": ("m/s2", "Maximum leg acceleration"),
}


def add_hexapod_parameters(slave: CueingSlave, defaults: dict[str, float]) -> None:
    """Register the hexapod parameters ``hexapod.<name>`` with the given defaults."""
    for name, (unit, description) in HEXAPOD_PARAMETERS.items():
        slave.add_parameter(f"hexapod.{name}", unit, description, defaults.get(name, 0.0))


def hexapod_parameter_values(slave: CueingSlave) -> dict[str, float]:
    return {name: slave.params[f"hexapod.{name}"] for name in HEXAPOD_PARAMETERS}
