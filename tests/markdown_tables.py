"""Reading the Markdown tables that the reports and pages write, for the tests."""


def table_after(md: str, heading: str) -> list[list[str]]:
    """Rows (lists of cells) of the first Markdown table after the line starting with `heading`, without
    the header and the alignment row."""
    lines = md.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith(heading))
    rows = []
    for line in lines[start + 1:]:
        if line.startswith("|"):
            rows.append([c.strip() for c in line.strip("|").split("|")])
        elif rows:
            break
    return rows[2:]
