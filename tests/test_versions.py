"""The pinned dependency set (constraints.txt) and the versions every run records."""

from pathlib import Path

from training.versions import direct_dependencies, pins, versions

CONSTRAINTS = Path(__file__).resolve().parents[1] / "constraints.txt"


def test_constraints_pin_every_direct_dependency_at_the_tested_version():
    pinned = {line.split("==")[0] for line in CONSTRAINTS.read_text().splitlines() if "==" in line}
    assert pinned == set(direct_dependencies())
    assert CONSTRAINTS.read_text() == pins(), (
        "the installed versions differ from constraints.txt: reinstall with `make setup` (after "
        "`rm -rf .venv`), or, after an upgrade that passes the tests, `python -m training.versions > "
        "constraints.txt`")


def test_runs_record_python_and_every_core_dependency():
    found = versions()
    assert {"python", "mujoco", "dm-control", "taichi", "torch", "stable-baselines3", "numpy"} <= set(found)
    assert all(v and v[0].isdigit() for v in found.values())
