"""The quick versions of the fluid validation cases pass (the same checks as the full runs, on smaller
grids with tolerances scaled to their resolution)."""

import json

import pytest

from fidelity.lbm import runtime
from fidelity.lbm.cases import load_all, row
from fidelity.lbm.validate import markdown_table, update_docs

runtime.init("cpu")
CASES = load_all()


@pytest.mark.parametrize("name", ["tgv2d", "tgv3d", "poiseuille", "stability"])
def test_quick_case_passes(name, tmp_path):
    rows = CASES[name](quick=True, out=tmp_path)
    assert rows, f"case {name} returned no rows"
    for r in rows:
        assert set(r) >= {"case", "quantity", "reference", "measured", "rel_error", "passed"}
        assert r["passed"], f"{r['quantity']}: measured {r['measured']:.6g}, reference {r['reference']:.6g}"


def test_markdown_table_escapes_pipes_in_quantities():
    quantity = "max |dp_body + dp_fluid| / peak |p_body|"
    table = markdown_table([row("fish_momentum", quantity, 0.0, 0.5, tol=0.02)])
    line = table.splitlines()[-1]
    assert line.replace("\\|", "").count("|") == 7 and "**NO**" in line


def test_update_docs_replaces_rows_by_case_and_quantity(tmp_path):
    """A run with other --set values adds its rows to the case's and replaces only those it measures again."""
    update_docs([row("fish_x", "a at 0.02 m", 1.0, 1.0, tol=0.1), row("fish_x", "b", 1.0, 2.0, tol=0.1)],
                docs=tmp_path)
    update_docs([row("fish_x", "a at 0.01 m", 1.0, 1.05, tol=0.1), row("fish_x", "b", 1.0, 1.0, tol=0.1)],
                docs=tmp_path)
    stored = {r["quantity"]: r["measured"] for r in json.loads((tmp_path / "validation.json").read_text())}
    assert stored == {"a at 0.02 m": 1.0, "a at 0.01 m": 1.05, "b": 1.0}
    assert "a at 0.02 m" in (tmp_path / "validation.md").read_text()
