"""Plain-text summary tables of KPI rows (the dicts of :mod:`antislip_ros.core.kpi`)."""
from __future__ import annotations

import math

COLUMNS = (
    ("strategy", "strategy", "{}"),
    ("seed", "seed", "{}"),
    ("stopped", "stopped", "{}"),
    ("stopping_distance_m", "stop [m]", "{:.2f}"),
    ("clean_rail_stopping_distance_m", "clean [m]", "{:.2f}"),
    ("stopping_distance_extension_pct", "ext [%]", "{:+.2f}"),
    ("braking_time_s", "time [s]", "{:.2f}"),
    ("mean_deceleration_m_s2", "decel [m/s2]", "{:.3f}"),
    ("adhesion_utilisation", "adh.util", "{:.3f}"),
    ("air_consumption_l", "air [l]", "{:.1f}"),
)
AXLE_COLUMNS = (
    ("axle", "axle", "{}"),
    ("max_abs_creepage", "max|creepage|", "{:.4f}"),
    ("time_beyond_peak_s", "beyond peak [s]", "{:.2f}"),
    ("locked_time_s", "locked [s]", "{:.2f}"),
    ("locked_distance_m", "slid locked [m]", "{:.2f}"),
    ("air_consumption_l", "air [l]", "{:.1f}"),
)


def _cell(value, fmt):
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "-"
    return fmt.format(value)


def table(rows, columns) -> str:
    """A fixed-width text table of ``rows`` (dicts) with ``columns`` (key, title, format)."""
    cells = [[title for _, title, _ in columns]]
    cells += [[_cell(row.get(key), fmt) for key, _, fmt in columns] for row in rows]
    widths = [max(len(r[i]) for r in cells) for i in range(len(columns))]
    lines = ["  ".join(c.rjust(w) for c, w in zip(r, widths)) for r in cells]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)


def summary(rows, per_axle: bool = True) -> str:
    """The run table, the worst axle per run (locked time, largest creepage), and per-axle tables."""
    out = [table(rows, COLUMNS)]
    worst = [{"strategy": r.get("strategy"), "seed": r.get("seed"),
              "locked_s": max(a["locked_time_s"] for a in r["axles"]),
              "slid_m": max(a["locked_distance_m"] for a in r["axles"]),
              "creep": max(a["max_abs_creepage"] for a in r["axles"])} for r in rows]
    out.append(table(worst, (("strategy", "strategy", "{}"), ("seed", "seed", "{}"),
                             ("locked_s", "worst locked [s]", "{:.2f}"), ("slid_m", "worst slid [m]", "{:.2f}"),
                             ("creep", "worst max|creepage|", "{:.4f}"))))
    if per_axle:
        for r in rows:
            out.append(f"axles of {r.get('strategy')} (seed {r.get('seed')}):\n" + table(r["axles"], AXLE_COLUMNS))
    return "\n\n".join(out)


def print_summary(rows, per_axle: bool = True) -> None:
    print(summary(rows, per_axle))
