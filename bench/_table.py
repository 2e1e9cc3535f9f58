"""Text tables of the benchmark scripts (a header row, right-aligned numbers)."""


def numeric_table(rows, columns, width=12, digits=".4f"):
    """Rows (dicts) as text: one column per name in ``columns``, ``width`` characters each
    (at least the name's length), ints as they are, other numbers with ``digits``
    (a format spec), a missing value as ``-``."""
    widths = [max(width, len(c)) for c in columns]
    lines = ["  ".join(f"{c:>{w}}" for c, w in zip(columns, widths))]
    for r in rows:
        cells = []
        for c, w in zip(columns, widths):
            v = r.get(c)
            cells.append(f"{'-':>{w}}" if v is None else
                         f"{v:>{w}d}" if isinstance(v, int) else f"{v:>{w}{digits}}")
        lines.append("  ".join(cells))
    return "\n".join(lines)
