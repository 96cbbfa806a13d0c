"""Run the LBM validation cases and report them against reference numbers.

    python -m fidelity.lbm.validate                      # every case, full size, updates docs/validation.md
    python -m fidelity.lbm.validate --case tgv2d --quick # small version (what the tests run)
    python -m fidelity.lbm.validate --case cylinder --set re=100 --set duration=20
    python -m fidelity.lbm.validate --list

Full runs merge their rows into docs/validation.json (a row replaces the one of the same case and
quantity; the case's other rows, e.g. from runs with other --set values, are kept) and rewrite the table
in docs/validation.md (text outside the table markers is kept). Quick runs write only under --out (default
runs/validation).
`--json` prints the rows as a JSON list on stdout. Exit code 1 when a row fails, 2 on bad input.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from fidelity.lbm.cases import load_all

DOCS = Path(__file__).resolve().parents[2] / "docs"
BEGIN, END = "<!-- BEGIN VALIDATION TABLE -->", "<!-- END VALIDATION TABLE -->"


def _parse_value(text: str):
    for conv in (int, float):
        try:
            return conv(text)
        except ValueError:
            pass
    return text


def _parse_sets(items: list[str]) -> dict:
    params = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise SystemExit(f"error: --set expects KEY=VALUE, got {item!r}")
        params[key] = _parse_value(value)
    return params


def markdown_table(rows: list[dict]) -> str:
    """The rows as a Markdown table; a "|" inside a quantity (|dp|, max |joint|) is escaped."""
    lines = ["| case | quantity | reference | measured | rel. error | pass |", "|---|---|---|---|---|---|"]
    for r in rows:
        mark = "yes" if r["passed"] else "**NO**"
        quantity = r["quantity"].replace("|", "\\|")
        lines.append(f"| {r['case']} | {quantity} | {r['reference']:.6g} | {r['measured']:.6g} "
                     f"| {r['rel_error']:.3%} | {mark} |")
    return "\n".join(lines)


def update_docs(rows: list[dict], docs: Path = DOCS) -> None:
    """Merge rows into docs/validation.json (by case and quantity) and rewrite the table in
    docs/validation.md."""
    docs.mkdir(parents=True, exist_ok=True)
    store_path = docs / "validation.json"
    store = json.loads(store_path.read_text()) if store_path.exists() else []
    fresh = {(r["case"], r["quantity"]) for r in rows}
    store = [r for r in store if (r["case"], r["quantity"]) not in fresh] + rows
    store.sort(key=lambda r: r["case"])
    store_path.write_text(json.dumps(store, indent=1) + "\n")
    md_path = docs / "validation.md"
    text = md_path.read_text() if md_path.exists() else "# LBM validation\n\n" + BEGIN + "\n" + END + "\n"
    head, _, rest = text.partition(BEGIN)
    _, _, tail = rest.partition(END)
    md_path.write_text(head + BEGIN + "\n" + markdown_table(store) + "\n" + END + tail)


def main(argv: list[str] | None = None) -> int:
    cases = load_all()
    p = argparse.ArgumentParser(prog="python -m fidelity.lbm.validate", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--case", action="append", help="case to run (repeatable); default: all")
    p.add_argument("--quick", action="store_true", help="small versions, as run by the tests")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="parameter passed to the case(s), e.g. re=100, duration=10")
    p.add_argument("--arch", default="cpu", help="taichi backend: cpu (default), cuda, vulkan, metal, auto")
    p.add_argument("--out", type=Path, default=Path("runs/validation"), help="folder for results")
    p.add_argument("--json", action="store_true", help="print the rows as a JSON list on stdout")
    p.add_argument("--list", action="store_true", help="list the cases and exit")
    args = p.parse_args(argv)
    if args.list:
        print("\n".join(sorted(cases)))
        return 0
    names = args.case or sorted(cases)
    unknown = [n for n in names if n not in cases]
    if unknown:
        p.error(f"unknown case(s) {unknown}; choose from {sorted(cases)}")
    params = _parse_sets(args.set)
    args.out.mkdir(parents=True, exist_ok=True)

    from fidelity.lbm import runtime

    runtime.init(args.arch)
    rows: list[dict] = []
    for name in names:
        t0 = time.perf_counter()
        try:
            new = cases[name](quick=args.quick, out=args.out, **params)
        except TypeError as err:
            p.error(f"case {name!r} does not accept the given parameters {sorted(params)}: {err}")
        for r in new:
            r.setdefault("wall_s", round(time.perf_counter() - t0, 2))
        rows += new
        if not args.json:
            print(markdown_table(new), flush=True)
    suffix = "_quick" if args.quick else ""
    (args.out / f"validation{suffix}.json").write_text(json.dumps(rows, indent=1) + "\n")
    if not args.quick:
        update_docs(rows)
    if args.json:
        print(json.dumps(rows))
    return 0 if all(r["passed"] for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
