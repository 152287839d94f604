"""The library files an FMU carries (build_fmu.LIBRARY_FILES) are an allow-list that
holds what the slaves import, and nothing that needs a master, plots or the CLI.

Static (ast) import closure of ``fmu_src/*.py`` through ``cueing/``: absolute
``cueing.x`` and relative imports, also those inside functions (lazy imports), and the
modules ``fmu_common`` imports by name with ``importlib.import_module``."""

from __future__ import annotations

import ast
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
LIBRARY = ROOT / "cueing"


def _module_file(name: str) -> Path | None:
    p = LIBRARY.joinpath(*name.split(".")[1:])
    for cand in (p / "__init__.py", p.with_suffix(".py")):
        if cand.is_file():
            return cand
    return None


def _imports(path: Path, module: str) -> set[str]:
    tree = ast.parse(path.read_text())
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    found: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names if a.name.split(".")[0] == "cueing"}
        elif isinstance(node, ast.ImportFrom):
            base = package
            for _ in range(max(node.level - 1, 0)):
                base = base.rpartition(".")[0]
            if node.level:
                name = f"{base}.{node.module}" if node.module else base
            else:
                name = node.module or ""
            if name.split(".")[0] != "cueing":
                continue
            found.add(name)
            found |= {f"{name}.{a.name}" for a in node.names if _module_file(f"{name}.{a.name}")}
    # importlib.import_module(f"{_LIBRARY_PACKAGE}.x") in fmu_common
    for m in re.finditer(r'import_module\(f"\{_LIBRARY_PACKAGE\}\.(\w+)"\)', path.read_text()):
        found.add(f"cueing.{m.group(1)}")
    for name in list(found):  # a module's packages are imported with it
        parts = name.split(".")
        found |= {".".join(parts[:i]) for i in range(1, len(parts))}
    return found


def _closure() -> set[str]:
    todo = [m for src in (ROOT / "fmu_src").glob("*.py") for m in _imports(src, "fmu_src")]
    seen: set[str] = set()
    while todo:
        name = todo.pop()
        path = _module_file(name)
        if name in seen or path is None:
            continue
        seen.add(name)
        todo += _imports(path, name)
    return {str(_module_file(m).relative_to(LIBRARY)) for m in seen}  # type: ignore[union-attr]


def test_the_allow_list_holds_every_module_the_slaves_import(build_module) -> None:
    allowed = set(build_module.LIBRARY_FILES)
    needed = _closure()
    assert {"safety.py", "state_format.py", "fmu_messages.py", "noc.py"} <= needed
    assert needed <= allowed, f"add to build_fmu.LIBRARY_FILES: {sorted(needed - allowed)}"
    extra = {f for f in allowed if f.endswith(".py")} - needed
    assert not extra, f"not imported by any slave, remove from LIBRARY_FILES: {sorted(extra)}"
    assert all((LIBRARY / f).is_file() for f in allowed)
    assert "kernels/_ckernels.c" in allowed  # compiled into the FMU


def test_no_vendored_module_imports_a_master_plots_or_the_cli(build_module) -> None:
    banned = re.compile(r"^\s*(?:from|import)\s+(fmpy|pythonfmu|matplotlib|plotly)\b")
    banned_local = re.compile(r"^\s*from\s+\.+(cli|cosim|report|report_html|runner)\b")
    for name in build_module.LIBRARY_FILES:
        if not name.endswith(".py"):
            continue
        for i, line in enumerate((LIBRARY / name).read_text().splitlines(), start=1):
            assert not banned.match(line), f"cueing/{name}:{i}: {line.strip()}"
            assert not banned_local.match(line), f"cueing/{name}:{i}: {line.strip()}"
    for name in ("cli.py", "cosim.py", "report.py", "runner.py", "compare.py", "sweep.py"):
        assert name not in build_module.LIBRARY_FILES
