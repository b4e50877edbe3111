"""The HTML report renders in a real headless browser (Debian's chromium): it loads, every
embedded image decodes, no console or script error, and the screenshot is not blank."""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from fidelity_helpers import fast_config
from mca_server.drives import scenarios
from mca_server.fidelity import omct, report

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")


def _chromium(*args: str) -> subprocess.CompletedProcess[str]:
    assert CHROMIUM, "chromium is required: apt-get install -y chromium"
    cmd = [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars",
           "--enable-logging=stderr", "--v=0", "--virtual-time-budget=8000", *args]  # fmt: skip
    return subprocess.run(cmd, capture_output=True, text=True, timeout=120, check=False)


@pytest.fixture(scope="module")
def built(tmp_path_factory: pytest.TempPathFactory) -> report.Report:
    out = tmp_path_factory.mktemp("report")
    short = scenarios.drive("double_lane_change", rate_hz=100.0)
    short = short[(short[:, 0] >= 2.0) & (short[:, 0] <= 7.0)]
    short[:, 0] -= short[0, 0]
    csv = out / "dlc_short.csv"
    scenarios.save_csv(csv, short)
    return report.build(
        fast_config(),
        [str(csv)],
        out,
        algorithms=("mpc", "washout", "washout_tuned"),
        omct_frequencies=omct.FREQUENCIES_RAD_S[5:7],
        agreement_stride=50,
        workers=2,
    )


def test_report_files_and_content(built: report.Report) -> None:
    out = built.html_path.parent
    text = built.html_path.read_text(encoding="utf-8")
    pngs = sorted(p.name for p in out.glob("*.png"))
    assert pngs == ["dlc_short-signals.png", "dlc_short-workspace.png", "omct-bode.png"]
    assert text.count("data:image/png;base64,") == 3
    assert (out / "metrics.csv").read_text().startswith("config,drive,algorithm")
    assert "Explicit vs implicit MPC" in text and "mpc / tuned washout" in text
    # The verdict per axis leads each drive; the full metrics are folded; transitions rows.
    assert text.count("<th class='l'>next best</th>") == 1 and "<details>" in text
    assert "Engage and park" in text and "park.sf_max" in text
    assert text.count("beyond the vehicle, mpc") == 1 and "excess_max" in text
    rows = {r["algorithm"]: r for r in built.drives[0].rows}
    assert set(rows) == {"mpc", "washout", "washout_tuned"}
    assert rows["mpc"]["violations"] == 0.0 and rows["washout_tuned"]["violations"] == 0.0
    assert "max_abs_diff" in built.agreement, built.agreement
    assert float(built.agreement["max_abs_diff"]) <= 1e-9  # type: ignore[arg-type]


def test_report_renders_in_headless_chromium(built: report.Report, tmp_path: Path) -> None:
    url = built.html_path.resolve().as_uri()
    dom = _chromium("--dump-dom", url)
    assert dom.returncode == 0, dom.stderr[-2000:]
    body = re.search(r"<body([^>]*)>", dom.stdout)
    assert body, dom.stdout[:500]
    attrs = body.group(1)
    assert 'data-images-ok="3"' in attrs, attrs  # every image decoded by the browser
    html_tag = re.search(r"<html([^>]*)>", dom.stdout)
    assert html_tag and "data-errors" not in html_tag.group(1) + attrs, (
        attrs
    )  # errors, console.error
    console = [ln for ln in dom.stderr.splitlines() if "CONSOLE" in ln or "Uncaught" in ln]
    assert console == [], console
    shot = tmp_path / "shot.png"
    res = _chromium(f"--screenshot={shot}", "--window-size=1280,2400", url)
    assert res.returncode == 0 and shot.exists(), res.stderr[-2000:]
    import matplotlib.pyplot as plt

    img = np.asarray(plt.imread(str(shot)), dtype=np.float64)
    assert img.shape[0] >= 2000 and img.shape[1] >= 1200
    gray = img[..., :3].mean(axis=2)
    assert gray.std() > 0.05  # text, tables and plots, not a blank page
    assert (gray < 0.5).mean() > 0.005  # some dark ink (text, curves)


def test_the_agreement_of_a_long_drive_checks_a_bounded_number_of_ticks(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Every stride-th tick, but at most MAX_AGREEMENT_TICKS per axis: a long first drive
    does not make the report wait for a Clarabel solve at a tenth of its ticks."""
    drive = scenarios.drive("double_lane_change")  # 1 kHz
    drive = drive[drive[:, 0] <= 3.0]
    ticks = drive.shape[0]
    monkeypatch.setattr(report, "MAX_AGREEMENT_TICKS", 100)
    agr = report._agreement(fast_config(), ("dlc", drive), 10)
    stride = int(agr["stride"])  # type: ignore[call-overload]
    assert stride == -(-ticks // 100) > 10
    checked = int(agr["points"]) + int(agr["infeasible"])  # type: ignore[call-overload]
    assert 0 < checked <= 4 * 100  # four axes
    assert float(agr["max_abs_diff"]) <= 1e-9  # type: ignore[arg-type]
