"""Shared fixtures: the FMUs are built once per test session into a temporary folder
(never into the working tree's build/fmu, so tests do not depend on a previous build)."""

from __future__ import annotations

import importlib.util
import os
import sys
from pathlib import Path

import pytest
from hypothesis import settings

ROOT = Path(__file__).resolve().parent.parent
_EXIT_STATUS = pytest.StashKey[int]()

# HYPOTHESIS_PROFILE=long: the nightly profile (tests/hypothesis_profiles.py sets the
# example counts of the property tests, which name their own counts in CI).
settings.register_profile("ci", deadline=None)
settings.register_profile("long", deadline=None, print_blob=True)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))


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


def pytest_sessionfinish(session: pytest.Session, exitstatus: int) -> None:
    session.config.stash[_EXIT_STATUS] = int(exitstatus)


@pytest.hookimpl(trylast=True)
def pytest_unconfigure(config: pytest.Config) -> None:
    """End the test process without interpreter finalisation (docs/known-gaps.md): the
    pythonfmu binaries loaded by the FMU tests stay in the process, and their library
    destructors at exit tear down Python state of a still-finalising interpreter, which
    now and then aborts with "corrupted double-linked list" *after* every test has passed
    (seen twice in some 20 full runs). The exit status is pytest's."""
    status = config.stash.get(_EXIT_STATUS, None)
    if status is None:
        return
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(status)
