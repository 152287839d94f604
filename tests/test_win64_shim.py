"""The win64 binary of the FMUs (issue 15, item 3): with Debian's mingw-w64 cross compiler
at build time, ``binaries/win64/<model>.dll`` is our shim (fmu_src/shim/fmi2_shim.c)
in front of pythonfmu's binary, renamed ``<model>.pythonfmu.dll``. Checked here as a file
(a PE32+ x86-64 DLL exporting the FMI 2.0 co-simulation API, importing only the Windows
system libraries, looking for python3.dll); it has never been run on
Windows: UNTESTED there (docs/fmu-vendor.md, "Windows")."""

from __future__ import annotations

import os
import shutil
import struct
import subprocess
import zipfile
from pathlib import Path

import pytest

OBJDUMP = shutil.which("x86_64-w64-mingw32-objdump")
FMI2_CS = [
    "fmi2GetTypesPlatform",
    "fmi2GetVersion",
    "fmi2SetDebugLogging",
    "fmi2Instantiate",
    "fmi2FreeInstance",
    "fmi2SetupExperiment",
    "fmi2EnterInitializationMode",
    "fmi2ExitInitializationMode",
    "fmi2Terminate",
    "fmi2Reset",
    "fmi2GetReal",
    "fmi2GetInteger",
    "fmi2GetBoolean",
    "fmi2GetString",
    "fmi2SetReal",
    "fmi2SetInteger",
    "fmi2SetBoolean",
    "fmi2SetString",
    "fmi2GetFMUstate",
    "fmi2SetFMUstate",
    "fmi2FreeFMUstate",
    "fmi2SerializedFMUstateSize",
    "fmi2SerializeFMUstate",
    "fmi2DeSerializeFMUstate",
    "fmi2GetDirectionalDerivative",
    "fmi2SetRealInputDerivatives",
    "fmi2GetRealOutputDerivatives",
    "fmi2DoStep",
    "fmi2CancelStep",
    "fmi2GetStatus",
    "fmi2GetRealStatus",
    "fmi2GetIntegerStatus",
    "fmi2GetBooleanStatus",
    "fmi2GetStringStatus",
]


@pytest.mark.parametrize("model", ["Vehicle", "Cueing", "Hexapod", "Platform"])
def test_win64_binary_is_the_shim(fmus: dict[str, Path], model: str, tmp_path: Path) -> None:
    with zipfile.ZipFile(fmus[model]) as z:
        names = set(z.namelist())
        if f"binaries/win64/{model}.pythonfmu.dll" not in names:
            if os.environ.get("CUEING_REQUIRE_WIN64_SHIM") == "1":  # .ci/run installs mingw
                pytest.fail("CUEING_REQUIRE_WIN64_SHIM=1 but the FMU has no win64 shim")
            pytest.skip("built without the mingw-w64 cross compiler: pythonfmu's own win64 dll")
        dll = z.read(f"binaries/win64/{model}.dll")
        real = z.read(f"binaries/win64/{model}.pythonfmu.dll")
    pe = struct.unpack_from("<I", dll, 0x3C)[0]
    assert dll[:2] == b"MZ" and dll[pe : pe + 4] == b"PE\0\0"
    assert struct.unpack_from("<H", dll, pe + 4)[0] == 0x8664  # x86-64
    # the shim's own messages and the Python DLL it looks for (the real binary's name is
    # built into instructions by the compiler, not kept as one string)
    assert b"cannot load pythonfmu's binary" in dll and b"python3.dll" in dll
    assert b"python3.dll" in real  # pythonfmu's binary imports the stable-ABI forwarder
    if OBJDUMP is None:
        if os.environ.get("CUEING_REQUIRE_WIN64_SHIM") == "1":
            pytest.fail("CUEING_REQUIRE_WIN64_SHIM=1 but no x86_64-w64-mingw32-objdump")
        pytest.skip("no x86_64-w64-mingw32-objdump to read the export table")
    path = tmp_path / f"{model}.dll"
    path.write_bytes(dll)
    dump = subprocess.run([OBJDUMP, "-p", str(path)], capture_output=True, text=True).stdout
    exported = {line.split()[-1] for line in dump.splitlines() if "] fmi2" in line}
    assert exported == set(FMI2_CS)
    imported = {line.split()[-1].lower() for line in dump.splitlines() if "DLL Name:" in line}
    assert imported <= {"kernel32.dll", "msvcrt.dll"}, imported
    # the Python lookup (docs/fmu-vendor.md, "Windows"): the DLL loaded by path from the
    # environments named by these variables (pyvenv.cfg's home for a virtual environment)
    # or python.exe's folder on PATH, the interpreter's program name next to it
    functions = {line.split()[-1] for line in dump.splitlines() if line.startswith("\t")}
    assert {"LoadLibraryExA", "GetModuleHandleA", "SearchPathA", "GetFileAttributesA",
            "GetModuleFileNameW"} <= functions  # fmt: skip
    for text in (b"CUEING_FMU_LIBPYTHON", b"CUEING_FMU_PYTHON_ENV", b"VIRTUAL_ENV",
                 b"CONDA_PREFIX", b"pyvenv.cfg", b"python.exe"):  # fmt: skip
        assert text in dll, text
    assert "python.exe".encode("utf-16-le") in dll  # the program name (wide)
