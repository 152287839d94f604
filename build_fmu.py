#!/usr/bin/env python
"""Build the FMUs of ``fmu_src/`` into FMI 2.0 co-simulation FMUs and validate them.

Usage::

    python build_fmu.py [--out build/fmu] [--only Vehicle Cueing ...] [--force]

For each FMU this script

1. copies the slave, ``fmu_src/fmu_common.py`` and the ``cueing`` library into a staging
   folder under names unique to that FMU and that source version
   (``cueing_<model>_<hash>``), rewriting the slave's two import lines accordingly, so that
   FMUs of different builds can share one Python interpreter (pythonfmu embeds a single
   interpreter per process) without one importing the other's modules;
2. writes ``resources/requirements.txt`` from the project's dependencies (what
   ``pythonfmu deploy`` installs on a user's machine) and ``resources/build_hash.txt``;
3. writes ``resources/python_env.json``: the Python version, prefix and site-packages of
   the environment running this script, which the slaves put on ``sys.path`` when the
   FMU's interpreter is not already running in a virtual environment (a C/C++ host);
4. builds with pythonfmu (``canGetAndSetFMUstate`` and ``canSerializeFMUstate`` on: our
   slaves save their whole state) — the slave base class adds the units, ``InitialUnknowns``
   and log categories that pythonfmu leaves out;
5. replaces the linux64 binary by a small C shim (``fmu_src/shim/fmi2_shim.c``, compiled
   with the system C compiler) that loads libpython with global symbol scope, then
   pythonfmu's binary (kept as ``binaries/linux64/<model>.pythonfmu.so``), and forwards
   the FMI calls: the FMU then runs in any host, not only in a Python process;
6. checks the result with ``fmpy.validation.validate_fmu`` and refuses an FMU with any
   message; the file appears in the output folder only when it is complete and valid.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import re
import shutil
import site
import subprocess
import sys
import sysconfig
import tempfile
import zipfile
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parent
FMU_SRC = ROOT / "fmu_src"
LIBRARY = ROOT / "cueing"
SHIM_SOURCE = FMU_SRC / "shim" / "fmi2_shim.c"
DEFAULT_OUT = ROOT / "build" / "fmu"

#: The library files an FMU carries (paths in ``cueing/``), an allow-list: the import
#: closure of the slaves in ``fmu_src/`` (tests/test_fmu_library_files.py checks it), the
#: modules ``fmu_common`` imports by name (fmu_messages, state_format) and the kernels' C
#: source (compiled into the FMU). Nothing else is vendored: the CLI, the fmpy master,
#: plots, reports and studies stay out, and changing them does not rebuild the FMUs.
LIBRARY_FILES: tuple[str, ...] = (
    "__init__.py",
    "_cache.py",
    "algorithms/__init__.py",
    "algorithms/base.py",
    "algorithms/bumpless.py",
    "algorithms/classical.py",
    "algorithms/lqg.py",
    "algorithms/lqg_coupled.py",
    "algorithms/mpc/__init__.py",
    "algorithms/mpc/constraints.py",
    "algorithms/mpc/coupled.py",
    "algorithms/mpc/preview.py",
    "algorithms/mpc/surge.py",
    "fileio.py",
    "fmu_messages.py",
    "frames.py",
    "hexapod.py",
    "io/__init__.py",
    "io/layouts.py",
    "io/points.py",
    "io/tracks.py",
    "kernels/__init__.py",
    "kernels/_ckernels.c",
    "kernels/reference.py",
    "lap.py",
    "noc.py",
    "perception.py",
    "phases.py",
    "platform.py",
    "safety.py",
    "state_format.py",
    "vehicle.py",
    "vestibular.py",
)
# Runtime dependencies of the vendored library (names as in pyproject.toml).
_RUNTIME_DEPENDENCIES = ("numpy", "scipy", "control", "slycot", "casadi", "osqp", "daqp")


@dataclass(frozen=True)
class FmuSpec:
    """One FMU: its model identifier (the slave class name) and its slave source file."""

    model: str
    source: str
    description: str


FMUS: tuple[FmuSpec, ...] = (
    FmuSpec("Vehicle", "vehicle_slave.py", "stand-in vehicle: braking manoeuvre or telemetry"),
    FmuSpec("Cueing", "cueing_slave.py", "motion cueing algorithm: car motion -> pose demand"),
    FmuSpec("Hexapod", "hexapod_slave.py", "hexapod inverse kinematics and limit checks"),
    FmuSpec("Platform", "platform_slave.py", "stand-in motion system: servos, FK, perception"),
)


class BuildError(RuntimeError):
    """An FMU could not be built or did not validate."""


def source_hash(spec: FmuSpec) -> str:
    """Hash of everything that goes into one FMU (slave, common module, library)."""
    h = hashlib.sha256()
    files = [FMU_SRC / spec.source, FMU_SRC / "fmu_common.py", ROOT / "pyproject.toml"]
    files.append(SHIM_SOURCE)
    files += [LIBRARY / name for name in LIBRARY_FILES]
    for path in files:
        h.update(str(path.relative_to(ROOT)).encode())
        h.update(path.read_bytes())
    return h.hexdigest()[:10]


def built_hash(fmu: Path) -> str | None:
    """The source hash recorded in a built FMU, or None if absent or unreadable."""
    try:
        with zipfile.ZipFile(fmu) as z:
            return z.read("resources/build_hash.txt").decode().strip()
    except (OSError, KeyError, zipfile.BadZipFile):
        return None


def is_up_to_date(spec: FmuSpec, out: Path = DEFAULT_OUT) -> bool:
    fmu = out / f"{spec.model}.fmu"
    return fmu.is_file() and built_hash(fmu) == source_hash(spec)


def _requirements() -> str:
    try:
        import tomllib
    except ModuleNotFoundError:  # Python 3.10
        import tomli as tomllib  # type: ignore[no-redef]
    deps = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["dependencies"]
    keep = [d for d in deps if re.split(r"[<>=!~;\[ ]", d, maxsplit=1)[0] in _RUNTIME_DEPENDENCIES]
    return "\n".join(keep) + "\n"


def python_environment() -> dict[str, object]:
    """The running interpreter's environment, as recorded in ``resources/python_env.json``."""
    include_system = True
    if sys.prefix != sys.base_prefix:  # a virtual environment: read its pyvenv.cfg
        include_system = False
        cfg = Path(sys.prefix) / "pyvenv.cfg"
        if cfg.is_file():
            for line in cfg.read_text(encoding="utf-8").splitlines():
                key, _, value = line.partition("=")
                if key.strip() == "include-system-site-packages":
                    include_system = value.strip().lower() == "true"
    return {
        "python": f"{sys.version_info.major}.{sys.version_info.minor}",
        "prefix": sys.prefix,
        "site_packages": [p for p in site.getsitepackages() if os.path.isdir(p)],
        "include_system_site_packages": include_system,
        "libpython": libpython_path(),
        "base_executable": base_executable(),
    }


def libpython_path() -> str:
    """Absolute path of the running interpreter's shared libpython ("" if it has none)."""
    libdir = sysconfig.get_config_var("LIBDIR") or ""
    for name in (sysconfig.get_config_var("INSTSONAME"), sysconfig.get_config_var("LDLIBRARY")):
        if name and ".so" in name:
            path = Path(libdir) / name
            if path.is_file():
                return str(path)
    return ""


def base_executable() -> str:
    """The base interpreter of the running (virtual) environment, as an absolute path.

    The shim starts the interpreter with this program name, from which Python finds its
    prefix: it must be the *base* installation's interpreter, never the virtual
    environment's (with the environment's own ``bin/python`` Python finds its
    ``pyvenv.cfg`` and runs inside the build environment whatever the FMU's lookup of
    ``python_env.json`` says). Python >= 3.11 gives it as ``sys._base_executable``; 3.10
    on POSIX sets that to the environment's ``bin/python`` itself, so then the base
    installation's ``bin/pythonX.Y`` (``sys.base_prefix``) is taken."""
    found = str(getattr(sys, "_base_executable", "") or "")
    in_venv = sys.prefix != sys.base_prefix
    if found and not (in_venv and _inside(found, sys.prefix)):
        return found
    if in_venv:
        version = f"{sys.version_info.major}.{sys.version_info.minor}"
        for name in (f"python{version}", f"python{sys.version_info.major}", "python"):
            candidate = Path(sys.base_prefix) / "bin" / name
            if candidate.is_file():
                return str(candidate)
        return os.path.realpath(sys.executable)  # a venv's python links to its base one
    return found or sys.executable


def _inside(path: str, folder: str) -> bool:
    """``path`` (not resolved: a venv's python is a link out of it) lies in ``folder``."""
    a, b = os.path.abspath(path), os.path.abspath(folder)
    return os.path.commonpath([a, b]) == b


def c_compiler() -> str | None:
    """The system C compiler: ``$CC``, else ``cc`` or ``gcc`` on the PATH."""
    cc = os.environ.get("CC")
    if cc:
        return cc
    return shutil.which("cc") or shutil.which("gcc")


def fmi2_headers() -> Path:
    """Folder of the FMI 2.0 headers (``fmi2Functions.h`` ...), as shipped with fmpy."""
    import fmpy

    path = Path(fmpy.__file__).parent / "c-code"
    if not (path / "fmi2Functions.h").is_file():
        raise BuildError(f"FMI 2.0 headers not found in {path} (fmpy installation)")
    return path


def compile_shim(model: str, dest: Path) -> None:
    """Compile the FMI 2 shim for ``model`` into ``dest`` (see fmu_src/shim/fmi2_shim.c)."""
    cc = c_compiler()
    if cc is None:
        raise BuildError(
            "no C compiler found (set CC or install gcc): it builds the FMU binary shim "
            "that makes the FMUs load in non-Python hosts"
        )
    soname = sysconfig.get_config_var("INSTSONAME") or ""
    if not libpython_path():
        print(
            f"warning: {sys.executable} has no shared libpython: {model}.fmu will run in "
            "Python hosts only (a C/C++ host needs a libpython to load)",
            file=sys.stderr,
        )
    cmd = [
        cc,
        "-std=c99",
        "-O2",
        "-Wall",
        "-shared",
        "-fPIC",
        "-fvisibility=hidden",
        f"-I{fmi2_headers()}",
        f'-DSHIM_REAL_BINARY="{model}.pythonfmu.so"',
        f'-DSHIM_LIBPYTHON="{libpython_path()}"',
        f'-DSHIM_LIBPYTHON_SONAME="{soname}"',
        f'-DSHIM_PYTHON_EXECUTABLE="{base_executable()}"',
        "-o",
        str(dest),
        str(SHIM_SOURCE),
        "-ldl",
        "-lpthread",
    ]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise BuildError(f"{model}: compiling the FMI shim failed:\n{' '.join(cmd)}\n{proc.stderr}")


#: Flags of the compiled kernels, as in setup.py (no fused multiply-add: both builds round
#: alike, so the library and the FMUs agree).
KERNEL_CFLAGS = ("-O2", "-std=c99", "-ffp-contract=off")
KERNEL_SOURCE = LIBRARY / "kernels" / "_ckernels.c"


def compile_kernels(dest_dir: Path) -> Path:
    """Compile ``cueing/kernels/_ckernels.c`` into ``dest_dir`` as a CPython extension.

    Ahead of time, at build: loading the FMU then costs a ``dlopen``, not a compilation
    (hosts unpack the FMU into a fresh folder on every load). Returns the module's path.
    """
    cc = c_compiler()
    if cc is None:
        raise BuildError(
            "no C compiler found (set CC or install gcc): it builds the compiled kernels "
            "(cueing/kernels/_ckernels.c) of the FMU"
        )
    suffix = sysconfig.get_config_var("EXT_SUFFIX") or ".so"
    dest = dest_dir / f"_ckernels{suffix}"
    include = sysconfig.get_paths()["include"]
    cmd = [cc, *KERNEL_CFLAGS, "-shared", "-fPIC", f"-I{include}", "-o", str(dest)]
    cmd += [str(KERNEL_SOURCE), "-lm"]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise BuildError(f"compiling the kernels failed:\n{' '.join(cmd)}\n{proc.stderr}")
    return dest


#: The mingw-w64 cross compiler of the win64 shim (``$CC_WIN64`` overrides; Debian package
#: gcc-mingw-w64-x86-64). Without it the win64 binary stays pythonfmu's own.
WIN64_CC = "x86_64-w64-mingw32-gcc"


def win64_compiler() -> str | None:
    """The win64 cross compiler: ``$CC_WIN64``, else ``x86_64-w64-mingw32-gcc`` on PATH."""
    return os.environ.get("CC_WIN64") or shutil.which(WIN64_CC)


def compile_shim_win64(model: str, dest: Path) -> bool:
    """Cross-compile the FMI 2 shim for win64 into ``dest`` (UNTESTED on Windows: see
    docs/fmu-vendor.md, "Windows"); False, with a note, if there is no cross compiler."""
    cc = win64_compiler()
    if cc is None:
        print(
            f"note: no {WIN64_CC} (Debian: apt-get install gcc-mingw-w64-x86-64): "
            f"{model}.fmu keeps pythonfmu's own win64 binary, without the shim",
            file=sys.stderr,
        )
        return False
    cmd = [
        cc,
        "-std=c99",
        "-O2",
        "-Wall",
        "-shared",
        f"-I{fmi2_headers()}",
        f'-DSHIM_REAL_BINARY="{model}.pythonfmu.dll"',
        '-DSHIM_LIBPYTHON_SONAME="python3.dll"',  # what pythonfmu's win64 binary imports
        "-o",
        str(dest),
        str(SHIM_SOURCE),
    ]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise BuildError(
            f"{model}: cross-compiling the win64 shim failed:\n{' '.join(cmd)}\n{proc.stderr}"
        )
    return True


def install_shim(fmu: Path, model: str, workdir: Path) -> None:
    """Rename pythonfmu's linux64 (and, with a mingw-w64 cross compiler, win64) binary in
    ``fmu`` and put the compiled shim in its place."""
    shims = {}
    shim = workdir / f"{model}.shim.so"
    compile_shim(model, shim)
    shims[f"binaries/linux64/{model}.so"] = (f"binaries/linux64/{model}.pythonfmu.so", shim)
    win = workdir / f"{model}.shim.dll"
    if compile_shim_win64(model, win):
        shims[f"binaries/win64/{model}.dll"] = (f"binaries/win64/{model}.pythonfmu.dll", win)
    rewritten = fmu.with_suffix(".shim.fmu")
    with zipfile.ZipFile(fmu) as src, zipfile.ZipFile(rewritten, "w", zipfile.ZIP_DEFLATED) as dst:
        names = src.namelist()
        for binary in shims:
            if binary not in names:
                raise BuildError(f"{model}: pythonfmu wrote no {binary}")
        for info in src.infolist():
            data = src.read(info)
            if info.filename in shims:
                info.filename = shims[info.filename][0]
            dst.writestr(info, data)
        for binary, (_real, path) in shims.items():
            info = zipfile.ZipInfo(binary, date_time=src.getinfo(binary).date_time)
            info.external_attr = 0o755 << 16
            info.compress_type = zipfile.ZIP_DEFLATED
            dst.writestr(info, path.read_bytes())
    os.replace(rewritten, fmu)


def _rewrite_imports(source: str, names: dict[str, str]) -> str:
    """Point ``import X`` / ``from X[.sub] import`` lines at the vendored copies."""
    for old, new in names.items():
        source, _n = re.subn(rf"^(\s*)(from|import) {old}\b", rf"\1\2 {new}", source, flags=re.M)
    return source


def _write_bumpless_designs(folder: Path) -> None:
    """Store the switched LQG's H-infinity designs (default parameters) with the library.

    ``hinfsyn`` needs slycot, which must not be loaded inside an FMU; the designs are
    synthesised here, in the build process, and the FMU reads them from the file.
    """
    if str(ROOT) not in sys.path:
        sys.path.insert(0, str(ROOT))
    from cueing.algorithms import bumpless
    from cueing.algorithms.lqg import precompute_bumpless_designs

    bumpless.write_cache(precompute_bumpless_designs(), folder / bumpless.CACHE_FILE.name)


def build_one(spec: FmuSpec, out: Path = DEFAULT_OUT) -> Path:
    """Build and validate one FMU; return the path of the ``.fmu`` file."""
    from fmpy.validation import validate_fmu
    from pythonfmu.builder import FmuBuilder

    digest = source_hash(spec)
    suffix = f"{spec.model.lower()}_{digest}"
    lib_name = f"cueing_{suffix}"
    common_name = f"fmu_common_{suffix}"
    slave_name = f"{Path(spec.source).stem}_{suffix}"
    out.mkdir(parents=True, exist_ok=True)

    with tempfile.TemporaryDirectory(prefix=f"build_{spec.model}_") as tmp:
        stage = Path(tmp) / "stage"
        stage.mkdir()
        for name in LIBRARY_FILES:
            (stage / lib_name / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(LIBRARY / name, stage / lib_name / name)
        compile_kernels(stage / lib_name / "kernels")
        shutil.copy2(FMU_SRC / "fmu_common.py", stage / f"{common_name}.py")
        if spec.model == "Cueing":
            _write_bumpless_designs(stage / lib_name / "algorithms")
        slave_src = (FMU_SRC / spec.source).read_text()
        slave_src = _rewrite_imports(slave_src, {"cueing": lib_name, "fmu_common": common_name})
        script = stage / f"{slave_name}.py"
        script.write_text(slave_src)
        (stage / "requirements.txt").write_text(_requirements())
        (stage / "build_hash.txt").write_text(digest + "\n")
        (stage / "python_env.json").write_text(json.dumps(python_environment(), indent=2) + "\n")

        staged_fmu = Path(tmp) / f"{spec.model}.fmu"
        sys.path.insert(0, str(stage))
        try:
            FmuBuilder.build_FMU(
                script,
                dest=staged_fmu,
                project_files=[
                    stage / lib_name,
                    stage / f"{common_name}.py",
                    stage / "requirements.txt",
                    stage / "build_hash.txt",
                    stage / "python_env.json",
                ],
                canGetAndSetFMUstate=True,
                canSerializeFMUstate=True,
            )
        except Exception as exc:
            raise BuildError(f"{spec.model}: pythonfmu build failed: {exc}") from exc
        finally:
            sys.path.remove(str(stage))
            for mod in [m for m in sys.modules if suffix in m]:
                del sys.modules[mod]

        install_shim(staged_fmu, spec.model, Path(tmp))
        problems = validate_fmu(str(staged_fmu))
        if problems:
            raise BuildError(f"{spec.model}: validate_fmu reported: " + "; ".join(problems))
        final = out / f"{spec.model}.fmu"
        tmp_final = out / f".{spec.model}.fmu.partial"
        shutil.copy2(staged_fmu, tmp_final)
        os.replace(tmp_final, final)
    return final


def build_all(
    out: Path = DEFAULT_OUT, only: list[str] | None = None, force: bool = False, quiet: bool = False
) -> list[Path]:
    """Build every FMU (or those named in ``only``) that is missing or out of date."""
    specs = [s for s in FMUS if only is None or s.model in only]
    unknown = set(only or []) - {s.model for s in FMUS}
    if unknown:
        raise BuildError(
            f"unknown FMU(s) {sorted(unknown)}, expected any of {[s.model for s in FMUS]}"
        )
    paths = []
    current = []
    for spec in specs:
        path = out / f"{spec.model}.fmu"
        if force or not is_up_to_date(spec, out):
            if not quiet:
                print(f"building {path} ...", flush=True)
            build_one(spec, out)
        else:
            current.append(spec.model)
        paths.append(path)
    if current and not quiet:  # one line for all the FMUs that needed nothing
        print(f"FMUs up to date in {out}: {', '.join(current)}", flush=True)
    return paths


def variable_table(fmu: Path) -> str:
    """A markdown table of an FMU's variables (vector entries collapsed into one row)."""
    from fmpy import read_model_description

    md = read_model_description(str(fmu))
    rows: dict[tuple[str, ...], list[tuple[str, str, str]]] = {}
    for v in md.modelVariables:
        m = re.match(r"^(.*?)(\[\d+\]|\.(?:x|y|z|surge|sway|heave|roll|pitch|yaw))$", v.name)
        stem, member = (m.group(1), m.group(2)) if m else (v.name, "")
        desc = re.sub(r" \((x|y|z|surge|sway|heave|roll|pitch|yaw)\)$", "", v.description or "")
        key = (stem, v.causality, v.type, desc)
        start = "" if v.start is None else str(v.start)
        rows.setdefault(key, []).append((member, v.unit or "", start))
    lines = [
        "| variable | causality | type | unit | start | description |",
        "|---|---|---|---|---|---|",
    ]
    for (stem, causality, kind, desc), members in rows.items():
        names = [m for m, _, _ in members]
        if len(members) == 1 and not names[0]:
            name = stem
        elif names[0].startswith("["):
            name = f"{stem}[1..{len(members)}]"
        else:
            name = stem + ".{" + ",".join(n[1:] for n in names) + "}"
        units = ", ".join(dict.fromkeys(u for _, u, _ in members if u))
        starts = ", ".join(dict.fromkeys(s for _, _, s in members if s))
        lines.append(f"| `{name}` | {causality} | {kind} | {units} | {starts} | {desc} |")
    return "\n".join(lines)


#: The reference page holding the FMU variable tables (between the markers below).
FMU_DOC = ROOT / "docs" / "fmus.md"
_TABLES_BEGIN = "<!-- fmu-tables:begin -->"
_TABLES_END = "<!-- fmu-tables:end -->"


def tables_markdown(paths: list[Path]) -> str:
    """The FMU variable tables of ``docs/fmus.md``: one table per FMU."""
    parts = []
    for path in paths:
        spec = next(s for s in FMUS if s.model == path.stem)
        parts.append(f"## {spec.model}.fmu — {spec.description}\n\n{variable_table(path)}\n")
    return "\n".join(parts)


def doc_with_tables(doc: str, tables: str) -> str:
    """``doc`` with the text between the FMU-table markers replaced by ``tables``."""
    head, sep, rest = doc.partition(_TABLES_BEGIN)
    _, sep2, tail = rest.partition(_TABLES_END)
    if not sep or not sep2:
        raise BuildError(f"{FMU_DOC.name} lacks the markers {_TABLES_BEGIN} ... {_TABLES_END}")
    return f"{head}{_TABLES_BEGIN}\n{tables}{_TABLES_END}{tail}"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help="output folder")
    parser.add_argument("--only", nargs="+", help="build only these FMUs")
    parser.add_argument("--force", action="store_true", help="rebuild even if up to date")
    parser.add_argument("--tables", action="store_true", help="print the FMU variable tables")
    parser.add_argument(
        "--update-docs",
        "--update-readme",
        dest="update_docs",
        action="store_true",
        help="write the FMU tables into docs/fmus.md (--update-readme: the former name)",
    )
    parser.add_argument(
        "--references",
        type=Path,
        metavar="DIR",
        help="also write FMI cross-check folders (<Model>/<Model>.fmu, _in.csv, _ref.csv, "
        "_ref.opt) of the default experiment into DIR, for `cueing validate`",
    )
    args = parser.parse_args(argv)
    try:
        paths = build_all(args.out, args.only, args.force, quiet=args.tables)
        if args.tables:
            print(tables_markdown(paths))
        if args.references:
            sys.path.insert(0, str(ROOT))
            from cueing.validate import write_references

            folders = write_references({p.stem: p for p in paths}, args.references)
            for folder in folders.values():
                print(f"wrote {folder}")
        if args.update_docs:
            text = doc_with_tables(FMU_DOC.read_text(encoding="utf-8"), tables_markdown(paths))
            tmp = FMU_DOC.with_suffix(".md.partial")
            tmp.write_text(text, encoding="utf-8")
            os.replace(tmp, FMU_DOC)
    except BuildError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
