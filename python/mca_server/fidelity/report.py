"""``mca report``: one self-contained HTML page (plus its PNGs and metrics) for some drives.

For each drive: vehicle vs simulator specific force per axis, raw and perceived (otolith),
for every algorithm; platform position, angle and angular rate against their limits; the
metrics table with the baselines side by side. Once: the OMCT Bode plots (explicit MPC and
classical washout), the explicit-vs-implicit law agreement, and a summary table. PNGs are
embedded as base64 *and* written beside the HTML; ``metrics.csv`` / ``metrics.json`` /
``omct.json`` hold every number.

Work is split into pure jobs (one per drive, one per OMCT algorithm and frequency) on a
``ProcessPoolExecutor`` with one worker per core. OMCT results are cached per config hash
and algorithm in the table cache directory (they only depend on the config).
"""

from __future__ import annotations

import base64
import html
import io
import json
import math
import time
from collections.abc import Sequence
from concurrent.futures import Future, ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from mca_server.config import Config
from mca_server.drives import library
from mca_server.fidelity import actuators_plot, evaluate, metrics, omct, report_tables

FloatArray = NDArray[np.float64]
G_M_S2 = 9.80665
OMCT_VERSION = 1
OMCT_ALGORITHMS = ("mpc", "washout")
COLORS = {"vehicle": "black", "mpc": "tab:blue", "washout": "tab:orange",
          "washout_tuned": "tab:brown", "adaptive": "tab:green", "implicit": "tab:red",
          "optimal": "tab:purple"}  # fmt: skip
MAX_PLOT_POINTS = 4000
#: The explicit/implicit agreement checks at most this many ticks per axis (a Clarabel solve
#: each): every ``agreement_stride``-th tick, sparser on a long drive (the 90 s city drive
#: at every 10th tick took 36 s of a report's 50).
MAX_AGREEMENT_TICKS = 2000


@dataclass
class DriveResult:
    label: str
    rows: list[dict[str, object]]  # one metrics row per algorithm
    pngs: dict[str, bytes]  # name -> PNG
    elapsed_s: float = 0.0


@dataclass
class Report:
    """What ``build`` produced (paths and every number)."""

    html_path: Path
    drives: list[DriveResult]
    omct: dict[str, dict[str, list[omct.Point]]]
    agreement: dict[str, object] = field(default_factory=dict)
    elapsed_s: float = 0.0


def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _png(fig: Any) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=72)
    _plt().close(fig)
    return buf.getvalue()


def _stride(n: int) -> int:
    return max(1, n // MAX_PLOT_POINTS)


def _signals_png(label: str, veh: FloatArray, sims: dict[str, FloatArray]) -> bytes:
    plt = _plt()
    fig, axs = plt.subplots(3, 2, figsize=(13, 8.5), sharex=True)
    t = next(iter(sims.values()))[:, 0]
    s = _stride(len(t))
    dt = float(np.median(np.diff(t)))
    for i, (name, vcol, scol) in enumerate((("surge", 1, 16), ("sway", 2, 17), ("heave", 3, 18))):
        off = G_M_S2 if name == "heave" else 0.0
        v = veh[:, vcol] - off
        pv = metrics.perceive("sf", v, dt)
        axs[i, 0].plot(t[::s], v[::s], color="black", lw=1.6, label="vehicle")
        axs[i, 1].plot(t[::s], pv[::s], color="black", lw=1.6, label="vehicle")
        for alg, sim in sims.items():
            f = sim[:, scol] - off
            axs[i, 0].plot(t[::s], f[::s], color=COLORS.get(alg), lw=1.0, label=alg)
            axs[i, 1].plot(t[::s], metrics.perceive("sf", f, dt)[::s], color=COLORS.get(alg),
                           lw=1.0, label=alg)  # fmt: skip
        unit = {"surge": "f_x", "sway": "f_y", "heave": "f_z - g"}[name]
        axs[i, 0].set_ylabel(f"{name}: {unit} [m/s²]")
        axs[i, 0].grid(alpha=0.3)
        axs[i, 1].grid(alpha=0.3)
    axs[0, 0].set_title("specific force (raw)")
    axs[0, 1].set_title("perceived specific force (otolith model)")
    axs[0, 0].legend(loc="upper right", fontsize=8)
    axs[2, 0].set_xlabel("t [s]")
    axs[2, 1].set_xlabel("t [s]")
    fig.suptitle(f"{label}: vehicle vs simulator")
    fig.tight_layout()
    return _png(fig)


def _workspace_png(label: str, cfg: Config, sims: dict[str, FloatArray]) -> bytes:
    plt = _plt()
    fig, axs = plt.subplots(3, 3, figsize=(13, 8.5), sharex=True)
    t = next(iter(sims.values()))[:, 0]
    s = _stride(len(t))
    panels = [
        (0, 0, 1, "x [m]", cfg.translation["surge"].position_m),
        (0, 1, 2, "y [m]", cfg.translation["sway"].position_m),
        (0, 2, 3, "z [m]", cfg.translation["heave"].position_m),
        (1, 0, 4, "roll [deg]", cfg.rotation["roll"].angle_rad),
        (1, 1, 5, "pitch [deg]", cfg.rotation["pitch"].angle_rad),
        (1, 2, 6, "yaw [deg]", cfg.rotation["yaw"].angle_rad),
        (2, 0, 13, "roll rate [deg/s]", cfg.rotation["roll"].rate_rad_s),
        (2, 1, 14, "pitch rate [deg/s]", cfg.rotation["pitch"].rate_rad_s),
        (2, 2, 15, "yaw rate [deg/s]", cfg.rotation["yaw"].rate_rad_s),
    ]
    for r, c, col, name, lim in panels:
        ax = axs[r, c]
        k = 1.0 if r == 0 else 180.0 / math.pi
        for alg, sim in sims.items():
            ax.plot(t[::s], k * sim[::s, col], color=COLORS.get(alg), lw=1.0, label=alg)
        ax.axhline(k * lim, color="red", ls="--", lw=0.8)
        ax.axhline(-k * lim, color="red", ls="--", lw=0.8)
        ax.set_ylabel(name)
        ax.grid(alpha=0.3)
    axs[0, 0].legend(loc="upper right", fontsize=8)
    for c in range(3):
        axs[2, c].set_xlabel("t [s]")
    fig.suptitle(f"{label}: platform motion against its limits (red dashed)")
    fig.tight_layout()
    return _png(fig)


def drive_job(cfg: Config, label: str, drive: FloatArray, algorithms: Sequence[str]) -> DriveResult:
    """Pure: simulate every algorithm on one drive, its metrics and its two figures."""
    t0 = time.perf_counter()
    sims: dict[str, FloatArray] = {}
    rows = []
    for a in algorithms:
        sims[a], measured = evaluate.measure(cfg, drive, a)
        row: dict[str, object] = {"config": cfg.source, "drive": label, "algorithm": a}
        row.update(measured)
        rows.append(row)
    t = next(iter(sims.values()))[:, 0]
    veh = metrics.resample_vehicle(drive, t)
    pngs = {
        "signals": _signals_png(label, veh, sims),
        "workspace": _workspace_png(label, cfg, sims),
    }
    if cfg.hexapod is not None:
        stride = _stride(len(t))
        pngs["actuators"] = _png(actuators_plot.png(label, cfg, sims, _plt(), stride))
        for row, sim in zip(rows, sims.values(), strict=True):
            row.update(actuators_plot.summary(cfg, sim))
    return DriveResult(label, rows, pngs, time.perf_counter() - t0)


def omct_job(cfg: Config, algorithm: str, omega_rad_s: float) -> dict[str, list[omct.Point]]:
    """Pure: every OMCT test of one algorithm at one frequency."""
    from mca_server.online.cue import cue

    def run(d: FloatArray) -> FloatArray:
        return cue(cfg, d, algorithm=algorithm)

    return omct.omct(run, cfg, frequencies=(omega_rad_s,))


def _omct_cache_path(cfg: Config, algorithm: str) -> Path:
    from mca_server.offline.table_builder import cache_dir

    return cache_dir() / f"omct-v{OMCT_VERSION}-{cfg.hash}-{algorithm}.json"


def _load_omct(path: Path) -> dict[str, list[omct.Point]] | None:
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
        return {k: [omct.Point(**p) for p in v] for k, v in data.items()}
    except (OSError, ValueError, TypeError):
        return None


def _save_omct(path: Path, res: dict[str, list[omct.Point]]) -> None:
    from mca_server.offline.table_builder import write_atomic

    data = {k: [p.__dict__ for p in v] for k, v in res.items()}
    write_atomic(path, json.dumps(data).encode())


def _bode_png(results: dict[str, dict[str, list[omct.Point]]]) -> bytes:
    plt = _plt()
    tests = list(omct.DIRECT + omct.CROSS)
    fig, axs = plt.subplots(4, 4, figsize=(14, 10))
    for i, name in enumerate(tests):
        r, c = 2 * (i // 4), i % 4
        ga, pa = axs[r, c], axs[r + 1, c]
        for alg, res in results.items():
            pts = res.get(name, [])
            w = [p.omega_rad_s for p in pts]
            ga.loglog(w, [max(p.gain, 1e-4) for p in pts], "o-", ms=3, color=COLORS.get(alg),
                      label=alg)  # fmt: skip
            pa.semilogx(w, [p.phase_deg for p in pts], "o-", ms=3, color=COLORS.get(alg))
        unit = "rad/(m/s²)" if name in omct.CROSS else "-"
        ga.set_title(f"{name} gain [{unit}]", fontsize=9)
        pa.set_title(f"{name} phase [deg]", fontsize=9)
        pa.set_ylim(-180, 180)
        for ax in (ga, pa):
            ax.grid(alpha=0.3, which="both")
        pa.set_xlabel("ω [rad/s]", fontsize=8)
    axs[0, 0].legend(fontsize=8)
    fig.suptitle("Objective Motion Cueing Test (ICAO 9625): gain and phase")
    fig.tight_layout()
    return _png(fig)


def build(
    cfg: Config,
    sources: Sequence[str],
    out_dir: str | Path,
    *,
    algorithms: Sequence[str] = evaluate.DEFAULT_ALGORITHMS,
    with_omct: bool = True,
    omct_frequencies: Sequence[float] = omct.FREQUENCIES_RAD_S,
    agreement_stride: int = 10,
    workers: int | None = None,
) -> Report:
    """Write ``report.html`` (+ PNGs, metrics) for ``sources`` (built-in names, CSV, MCAP)."""
    t0 = time.perf_counter()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    drives = library.expand(sources)
    evaluate.prepare_tables([cfg])
    if "washout_tuned" in algorithms:
        evaluate.tuned(cfg)  # its table, written once before the workers read it
    n_workers = workers or evaluate.default_workers()
    omct_res: dict[str, dict[str, list[omct.Point]]] = {}
    pending_omct: dict[str, list[Future[dict[str, list[omct.Point]]]]] = {}
    with ProcessPoolExecutor(max_workers=n_workers) as pool:
        if with_omct:
            full = tuple(omct_frequencies) == omct.FREQUENCIES_RAD_S
            for alg in OMCT_ALGORITHMS:
                cached = _load_omct(_omct_cache_path(cfg, alg)) if full else None
                if cached is not None:
                    omct_res[alg] = cached
                else:
                    pending_omct[alg] = [
                        pool.submit(omct_job, cfg, alg, w) for w in omct_frequencies
                    ]
        drive_futs = [pool.submit(drive_job, cfg, lbl, d, tuple(algorithms)) for lbl, d in drives]
        agreement = _agreement(cfg, drives[0], agreement_stride) if drives else {}
        results = [f.result() for f in drive_futs]
        for alg, futs in pending_omct.items():
            merged: dict[str, list[omct.Point]] = {}
            for f in futs:
                for k, v in f.result().items():
                    merged.setdefault(k, []).extend(v)
            omct_res[alg] = merged
            if full:
                _save_omct(_omct_cache_path(cfg, alg), merged)
    rows = [r for d in results for r in d.rows]
    evaluate.write_csv(str(out / "metrics.csv"), rows)
    evaluate.write_json(str(out / "metrics.json"), rows)
    pngs: dict[str, bytes] = {}
    for d in results:
        for name, data in d.pngs.items():
            pngs[f"{_slug(d.label)}-{name}.png"] = data
    if omct_res:
        pngs["omct-bode.png"] = _bode_png(omct_res)
        (out / "omct.json").write_text(
            json.dumps({a: _finite(omct.to_rows(r)) for a, r in omct_res.items()}, indent=1),
            encoding="utf-8",
        )
    for name, data in pngs.items():
        (out / name).write_bytes(data)
    report = Report(out / "report.html", results, omct_res, agreement)
    report.elapsed_s = time.perf_counter() - t0
    (out / "report.html").write_text(_html(cfg, report, pngs), encoding="utf-8")
    return report


def _agreement(cfg: Config, drive: tuple[str, FloatArray], stride: int) -> dict[str, object]:
    """Explicit vs implicit law at the θ of the explicit run of one drive (every stride-th
    tick, at most ``MAX_AGREEMENT_TICKS`` per axis)."""
    from mca_server.fidelity import baselines
    from mca_server.offline.table_builder import cached_table_path
    from mca_server.online.cue import cue

    label, veh = drive
    path = cached_table_path(cfg)
    try:
        sim = cue(cfg, veh, algorithm="mpc")
        stride = max(stride, -(-sim.shape[0] // MAX_AGREEMENT_TICKS))
        agr = baselines.law_agreement(cfg, veh, sim, path, stride=stride)
    except Exception as exc:  # reported in the page, never hides the rest of the report
        return {"drive": label, "error": f"{type(exc).__name__}: {exc}"}
    return {
        "drive": label,
        "stride": stride,
        "points": agr.points,
        "infeasible": agr.infeasible,
        "max_abs_diff": agr.max_abs_diff,
        "max_abs_diff_raw": agr.max_abs_diff_raw,
        "per_axis": agr.per_axis,
    }


def _finite(rows: list[dict[str, float | str]]) -> list[dict[str, float | str | None]]:
    """JSON has no inf/NaN: write null."""
    return [
        {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in r.items()}
        for r in rows
    ]


def _slug(label: str) -> str:
    return "".join(c if c.isalnum() or c in "-_" else "_" for c in label)


_CSS = """
body{font-family:system-ui,sans-serif;margin:2em;max-width:1400px;color:#222}
table{border-collapse:collapse;margin:1em 0;font-size:13px}
td,th{border:1px solid #ccc;padding:3px 8px;text-align:right}
th{background:#f0f0f0} td.l,th.l{text-align:left}
img{max-width:100%;border:1px solid #ddd;margin:0.5em 0}
.bad{color:#b00;font-weight:bold} .good{color:#070}
"""

# Sets data-images-ok on <body> once every image has decoded (checked by the test in a real
# browser) and records any script error in data-errors.
_JS = """
function mcaRecordError(msg) {
  var b = document.body || document.documentElement;
  b.setAttribute('data-errors', (b.getAttribute('data-errors') || '') + String(msg) + ';');
}
window.addEventListener('error', function (e) { mcaRecordError(e.message); }, true);
(function () {
  var orig = console.error;
  console.error = function () { mcaRecordError(Array.prototype.join.call(arguments, ' '));
    return orig.apply(console, arguments); };
})();
window.addEventListener('load', function () {
  var imgs = Array.prototype.slice.call(document.images);
  var ok = imgs.length > 0 && imgs.every(function (i) { return i.complete && i.naturalWidth > 0; });
  document.body.setAttribute('data-images-ok', ok ? String(imgs.length) : 'no');
});
"""


def _img(name: str, data: bytes) -> str:
    b64 = base64.b64encode(data).decode("ascii")
    return f'<img alt="{html.escape(name)}" src="data:image/png;base64,{b64}">'


def _html(cfg: Config, rep: Report, pngs: dict[str, bytes]) -> str:
    parts = [
        "<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>",
        "<title>mca cueing report</title>",
        f"<style>{_CSS}</style><script>{_JS}</script></head><body>",
        "<h1>Motion cueing report</h1>",
        f"<p>Config <code>{html.escape(cfg.source)}</code> (hash <code>{cfg.hash[:12]}</code>)."
        f" Generated in {rep.elapsed_s:.1f} s. Metrics: <code>mca_server.metrics</code>; "
        "perceived = otolith model of Telban &amp; Cardullo (K=0.4, τa=13.2 s, τL=5.33 s, "
        "τs=0.66 s); false cue = perceived sim and vehicle of opposite sign, both above "
        "0.15 m/s²; beyond the vehicle = the largest raw cue past the vehicle's own signal (the "
        "difference of magnitudes where both have the same sign, the cue's magnitude where "
        "they differ). Raw numbers: <code>metrics.csv</code>, <code>omct.json</code>.</p>",
        "<h2>Summary</h2>",
        report_tables.summary_table([(d.label, d.rows) for d in rep.drives]),
        "<h2>Engage and park</h2><p>Supervised run of each core algorithm: engage into the "
        "drive's first sample, the drive, then a stale-input park (targets 0.3 m/s², 3 °/s; "
        "<code>park.sf_start</code> is the felt force the tilt holds when the park starts; "
        "<code>park.sf_floor</code>, shown where <code>park.sf_max</code> misses its target, "
        "is the least any park within the limits could keep from that start). "
        "<code>return_overshoot</code>: the rail's largest swing past neutral the drive did "
        "not ask for, as a share of the excursion before it (target 0.1).</p>",
        report_tables.transitions_table([(d.label, d.rows) for d in rep.drives]),
    ]
    if rep.agreement:
        parts.append("<h2>Explicit vs implicit MPC</h2>")
        a = rep.agreement
        if "error" in a:
            parts.append(f"<p class='bad'>not computed: {html.escape(str(a['error']))}</p>")
        else:
            per = a.get("per_axis", {})
            assert isinstance(per, dict)
            per_txt = ", ".join(f"{k} {v:.2e}" for k, v in per.items())
            diff = float(a["max_abs_diff"])  # type: ignore[arg-type]
            cls = "good" if diff <= 1e-6 else "bad"
            parts.append(
                f"<p>Explicit law vs Clarabel solve of the same mp-QP at the θ of every "
                f"{a['stride']}th tick of the explicit run of <b>{html.escape(str(a['drive']))}"
                f"</b>: {a['points']} points, largest |Δu| = <span class='{cls}'>{diff:.2e}"
                f"</span> ({per_txt}) after active-set polishing of Clarabel's solution, "
                f"{float(a['max_abs_diff_raw']):.2e} against Clarabel's interior-point "  # type: ignore[arg-type]
                f"solution as returned; {a['infeasible']} θ outside the feasible set "
                "(fallback).</p>"
            )
    for d in rep.drives:
        slug = _slug(d.label)
        parts.append(f"<h2>Drive: {html.escape(d.label)}</h2>")
        parts.append(report_tables.drive_table(d.rows))
        for name in ("signals", "workspace", "actuators"):
            key = f"{slug}-{name}.png"
            if key in pngs:
                parts.append(_img(key, pngs[key]))
    if "omct-bode.png" in pngs:
        parts.append("<h2>Objective Motion Cueing Test</h2>")
        parts.append(
            "<p>ICAO 9625 frequencies 0.1–15.85 rad/s through the whole algorithm; amplitudes "
            "0.3 m/s² (surge, sway), 0.2 m/s² (heave), rates at 30% of the rate, angle and "
            "acceleration limits; gain and phase by least squares over whole periods after "
            "max(2 periods, 10 s) of settling (<code>mca_server.omct</code>).</p>"
        )
        parts.append(_img("omct-bode.png", pngs["omct-bode.png"]))
    parts.append("</body></html>")
    return "\n".join(parts)
