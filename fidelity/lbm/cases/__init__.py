"""Registry of named validation cases for `python -m fidelity.lbm.validate`.

A case is a function `fn(quick: bool, out: Path, **params) -> list[dict]` registered with
`@register("name")`; each returned row has the keys `case`, `quantity`, `reference`, `measured`,
`rel_error`, `passed` (use `row(...)` to build one) and may carry a `note`. `out` is a folder for the
case's own artefacts (force histories, fields). Modules in this package are imported by the validate
command, so a new case only needs a new module here.
"""

from __future__ import annotations

import importlib
import pkgutil
from collections.abc import Callable

CASES: dict[str, Callable[..., list[dict]]] = {}


def register(name: str):
    """Decorator adding a case function to the registry under `name`."""

    def wrap(fn):
        if name in CASES:
            raise ValueError(f"validation case {name!r} registered twice")
        CASES[name] = fn
        return fn

    return wrap


def row(case: str, quantity: str, reference: float, measured: float, passed: bool | None = None,
        tol: float | None = None, note: str = "") -> dict:
    """One result row; `passed` defaults to |rel_error| <= tol when a tolerance is given."""
    reference, measured = float(reference), float(measured)
    rel = abs(measured - reference) / abs(reference) if reference != 0 else abs(measured)
    if passed is None:
        if tol is None:
            raise ValueError("give either passed= or tol=")
        passed = rel <= tol
    return {"case": case, "quantity": quantity, "reference": reference, "measured": measured,
            "rel_error": rel, "passed": bool(passed), "note": note}


def load_all() -> dict[str, Callable[..., list[dict]]]:
    """Import every case module of this package and return the registry."""
    for mod in pkgutil.iter_modules(__path__):
        importlib.import_module(f"{__name__}.{mod.name}")
    return CASES
