"""What the benchmark scripts share: their random packing, a timer, text tables and the CPU model."""
import platform
import time

import numpy as np

R0 = 1e-3   # mean sphere radius of the benchmark packings [m]


def packing(n, seed=1):
    """``n`` spheres of radii 0.8-1.2 R0 [m] in a random cloud of porosity 0.7 in a cube;
    returns ``(centers, radii, lo, hi)``."""
    from dem_core.packing import random_cloud

    side = (n * 4.0 / 3.0 * np.pi * R0 ** 3 / (1.0 - 0.7)) ** (1.0 / 3.0)
    centers, radii = random_cloud((0, 0, 0), (side,) * 3, n=n, radius_range=(0.8 * R0, 1.2 * R0),
                                  seed=seed)
    return centers, radii, np.zeros(3), np.full(3, side)


def clock(fn):
    """``(seconds, fn())``."""
    t = time.perf_counter()
    out = fn()
    return time.perf_counter() - t, out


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


def cpu_model():
    """``model name`` of /proc/cpuinfo, or the platform's processor string (None if neither)."""
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or None
