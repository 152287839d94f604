"""Shared fixtures: the FMUs are built once per test session into a temporary folder
(never into the working tree's build/fmu, so tests do not depend on a previous build)."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def _build_module():
    spec = importlib.util.spec_from_file_location("_test_build_fmu", ROOT / "build_fmu.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="session")
def build_module():
    """The project's build_fmu.py as a module."""
    return _build_module()


@pytest.fixture(scope="session")
def fmu_dir(tmp_path_factory: pytest.TempPathFactory, build_module) -> Path:
    """Folder holding freshly built Vehicle, Cueing, Hexapod and Platform FMUs."""
    out = tmp_path_factory.mktemp("fmu")
    build_module.build_all(out, quiet=True)
    return out


@pytest.fixture(scope="session")
def fmus(fmu_dir: Path) -> dict[str, Path]:
    return {name: fmu_dir / f"{name}.fmu" for name in ("Vehicle", "Cueing", "Hexapod", "Platform")}


@pytest.fixture
def instance(fmus: dict[str, Path]):
    """``instance(model, instance_name="inst")``: a :class:`test_fmus.Instance` of one of
    the session's FMUs, freed (fmi2FreeInstance) at the end of the test."""
    from test_fmus import Instance

    created: list[Instance] = []

    def make(name: str, instance_name: str = "inst") -> Instance:
        inst = Instance(fmus[name], instance_name)
        created.append(inst)
        return inst

    yield make
    for inst in created:
        try:
            inst.free()
        except Exception:
            continue
