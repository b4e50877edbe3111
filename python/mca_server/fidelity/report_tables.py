"""The HTML tables of ``mca report``: the summary, the verdict per axis, the transitions, and
each drive's full metrics (folded).

Verdict per axis (per drive): the algorithm with the least RMSE on that axis, how much lower
it is than the next best (ratio), and its false cue time beside the MPC's. Transitions: the
engage and stale-input park figures of the core's algorithms (``fidelity.transitions``).
"""

from __future__ import annotations

import html
import math
from collections.abc import Mapping, Sequence

from mca_server.fidelity import metrics

Row = Mapping[str, object]

#: Axes of the verdict and the unit of their RMSE.
VERDICT_AXES = (("surge", "m/s²"), ("sway", "m/s²"), ("heave", "m/s²"), ("yaw", "rad/s"))
#: Transition figures, in table order, and their targets (None: no target).
TRANSITIONS = (
    ("engage.sf_dev", 0.3), ("engage.tilt_rate_deg_s", 3.0), ("park.sf_start", None),
    ("park.sf_max", 0.3), ("park.sf_floor", None), ("park.tilt_rate_deg_s", 3.0),
    ("park.time_s", None), ("park.neutral", None), ("surge.return_overshoot", 0.1),
    ("sway.return_overshoot", 0.1),
)  # fmt: skip

#: A hexapod's actuator figures in the drive table (``actuators_plot.summary``).
HEXAPOD_METRICS = ("length_min_m", "length_max_m", "rate_max_m_s", "stroke_used", "speed_used")

DRIVE_METRICS = (
    ("summary", ("rmse_sf", "rmse_sf_perceived", "violations", "duration_s")),
    ("surge", ("rmse", "rmse_perceived", "corr", "delay_s", "false_cue_s", "excess_max",
               "excess_s", "pos_use", "vel_use", "tilt_use", "tilt_rate_use", "bound_pos",
               "bound_vel", "bound_acc", "bound_tilt", "bound_tilt_rate", "bound_tilt_acc")),
    ("sway", ("rmse", "rmse_perceived", "corr", "delay_s", "false_cue_s", "excess_max",
              "excess_s", "pos_use", "vel_use", "tilt_use", "tilt_rate_use", "bound_pos",
              "bound_vel", "bound_acc", "bound_tilt", "bound_tilt_rate", "bound_tilt_acc")),
    ("surge", tuple(f"core_bound_{b}" for b in metrics.BOUND_NAMES[1:])
              + tuple(f"core_tilt_bound_{b}" for b in metrics.BOUND_NAMES[1:])),
    ("sway", tuple(f"core_bound_{b}" for b in metrics.BOUND_NAMES[1:])
             + tuple(f"core_tilt_bound_{b}" for b in metrics.BOUND_NAMES[1:])),
    ("heave", ("rmse", "rmse_perceived", "corr", "pos_use", "vel_use")),
    ("yaw", ("rmse", "rmse_perceived", "corr", "delay_s", "false_cue_s", "tilt_use",
             "tilt_rate_use")),
)  # fmt: skip


def fmt(v: object) -> str:
    if isinstance(v, float):
        if math.isnan(v):
            return "–"
        return f"{v:.4g}"
    return html.escape(str(v))


def _num(row: Row, key: str) -> float:
    v = row.get(key)
    return float(v) if isinstance(v, int | float) else math.nan


def _ratio_cell(num: float, den: float, good: float) -> str:
    if not (math.isfinite(num) and math.isfinite(den)) or den <= 0.0:
        return "<td></td>"
    q = num / den
    return f"<td><span class='{'good' if q <= good else 'bad'}'>{q:.3f}</span></td>"


def summary_table(drives: Sequence[tuple[str, Sequence[Row]]]) -> str:
    """rmse_sf of every algorithm per drive, the MPC against both washouts, violations."""
    algs: list[str] = []
    for _, rows in drives:
        algs += [str(r["algorithm"]) for r in rows if str(r["algorithm"]) not in algs]
    head = "".join(f"<th>{html.escape(a)} rmse_sf</th>" for a in algs)
    out = [f"<table><tr><th class='l'>drive</th>{head}<th>mpc / Table 1 washout</th>"
           "<th>mpc / tuned washout</th><th>violations (all algorithms)</th></tr>"]  # fmt: skip
    for label, rows in drives:
        by = {str(r["algorithm"]): r for r in rows}
        cells = "".join(f"<td>{fmt(by[a].get('rmse_sf')) if a in by else ''}</td>" for a in algs)
        mpc = _num(by.get("mpc", {}), "rmse_sf")
        vs_t1 = _ratio_cell(mpc, _num(by.get("washout", {}), "rmse_sf"), 0.9)
        vs_tuned = _ratio_cell(mpc, _num(by.get("washout_tuned", {}), "rmse_sf"), 0.9)
        viol = ", ".join(f"{a} {int(_num(by[a], 'violations'))}" for a in algs if a in by)
        out.append(f"<tr><td class='l'>{html.escape(label)}</td>{cells}{vs_t1}{vs_tuned}"
                   f"<td>{viol}</td></tr>")  # fmt: skip
    out.append("</table>")
    return "\n".join(out)


def verdict(rows: Sequence[Row]) -> list[dict[str, object]]:
    """Per axis: winner, its RMSE, the runner-up and the ratio, false cues and the largest cue
    beyond the vehicle's signal (winner, mpc)."""
    out = []
    for axis, unit in VERDICT_AXES:
        ranked = sorted(
            (r for r in rows if math.isfinite(_num(r, f"{axis}.rmse"))),
            key=lambda r: _num(r, f"{axis}.rmse"),
        )
        if not ranked:
            continue
        win = ranked[0]
        second = ranked[1] if len(ranked) > 1 else None
        mpc = next((r for r in rows if r["algorithm"] == "mpc"), None)
        out.append({
            "axis": axis, "unit": unit, "winner": str(win["algorithm"]),
            "rmse": _num(win, f"{axis}.rmse"),
            "runner_up": str(second["algorithm"]) if second else "",
            "ratio": _num(win, f"{axis}.rmse") / max(_num(second, f"{axis}.rmse"), 1e-12)
            if second else math.nan,
            "false_cue_s": _num(win, f"{axis}.false_cue_s"),
            "mpc_false_cue_s": _num(mpc, f"{axis}.false_cue_s") if mpc else math.nan,
            "excess_max": _num(win, f"{axis}.excess_max"),
            "mpc_excess_max": _num(mpc, f"{axis}.excess_max") if mpc else math.nan,
        })  # fmt: skip
    return out


def verdict_table(rows: Sequence[Row]) -> str:
    out = ["<table><tr><th class='l'>axis</th><th class='l'>best</th><th>RMSE</th>"
           "<th class='l'>next best</th><th>best / next</th><th>false cue of best (s)</th>"
           "<th>false cue of mpc (s)</th><th>beyond the vehicle, best</th>"
           "<th>beyond the vehicle, mpc</th></tr>"]  # fmt: skip
    for v in verdict(rows):
        out.append(
            f"<tr><td class='l'>{v['axis']}</td><td class='l'><b>{html.escape(str(v['winner']))}"
            f"</b></td><td>{fmt(v['rmse'])} {v['unit']}</td><td class='l'>"
            f"{html.escape(str(v['runner_up']))}</td><td>{fmt(v['ratio'])}</td>"
            f"<td>{fmt(v['false_cue_s'])}</td><td>{fmt(v['mpc_false_cue_s'])}</td>"
            f"<td>{fmt(v['excess_max'])} {v['unit']}</td>"
            f"<td>{fmt(v['mpc_excess_max'])} {v['unit']}</td></tr>"
        )
    out.append("</table>")
    return "\n".join(out)


def transitions_table(drives: Sequence[tuple[str, Sequence[Row]]]) -> str:
    """Engage and park of the core's algorithms per drive; figures beyond target in red."""
    head = "".join(f"<th>{html.escape(k)}</th>" for k, _ in TRANSITIONS)
    out = [f"<table><tr><th class='l'>drive</th><th class='l'>algorithm</th>{head}</tr>"]
    for label, rows in drives:
        for r in rows:
            if "park.sf_max" not in r:
                continue
            cells = []
            for k, target in TRANSITIONS:
                v = _num(r, k)
                cls = "bad" if target is not None and v > target else ""
                cells.append(f"<td><span class='{cls}'>{fmt(v)}</span></td>")
            out.append(f"<tr><td class='l'>{html.escape(label)}</td><td class='l'>"
                       f"{html.escape(str(r['algorithm']))}</td>{''.join(cells)}</tr>")  # fmt: skip
    out.append("</table>")
    return "\n".join(out)


def drive_table(rows: Sequence[Row]) -> str:
    """The verdict, then every metric of the drive folded in a <details>."""
    algs = [str(r["algorithm"]) for r in rows]
    out = [verdict_table(rows), "<details><summary>all metrics</summary>",
           "<table><tr><th class='l'>metric</th>"
           + "".join(f"<th>{html.escape(a)}</th>" for a in algs) + "</tr>"]  # fmt: skip
    for group, keys in DRIVE_METRICS:
        for k in keys:
            key = k if group == "summary" else f"{group}.{k}"
            cells = "".join(f"<td>{fmt(r.get(key, ''))}</td>" for r in rows)
            out.append(f"<tr><td class='l'>{html.escape(key)}</td>{cells}</tr>")
    for key in HEXAPOD_METRICS if rows and "stroke_used" in rows[0] else ():
        cells = "".join(f"<td>{fmt(r.get(key, ''))}</td>" for r in rows)
        out.append(f"<tr><td class='l'>actuators.{key}</td>{cells}</tr>")
    out.append("</table></details>")
    return "\n".join(out)
