"""Issue 13: every bad input of the list gets one clear line and exit code 2 (the error
contract of ``mca_server.cli``), never a traceback; a forged table is refused by both readers.

The log and recover cases are in ``test_hardening_logs.py``, the build's helper processes in
``test_build_orphans.py``, the ACL in ``test_security.py``."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import numpy as np
import pytest

from fidelity_helpers import NO_TREND
from mca_server import Table, _core, cli, config
from mca_server.errors import ConfigError, InputError, TableError
from mca_server.online.cue import cue
from synthetic_table import CONFIG, write_grid_table
from table_bytes import pack, parts, valid_table

DRIVE_HEADER = "t,ax,ay,az,p,q,r"


def run_cli(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str]:
    code = cli.main(list(argv))
    return code, capsys.readouterr().err


def one_error_line(err: str, command: str) -> str:
    """The one line of the contract, checked: ``mca <command>: error: ...``."""
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1, err
    assert lines[0].startswith(f"mca {command}: error: "), err
    assert "Traceback" not in err
    return lines[0]


def config_with(section: str, key: str, value: object) -> config.Config:
    """The default config with ``[section] key = value``."""
    data = tomllib.loads(config.default_text())
    data.setdefault(section, {})[key] = value
    return config.from_dict(data)


def drive(path: Path, rows: list[list[float]], header: str = DRIVE_HEADER) -> Path:
    path.write_text(header + "\n" + "".join(",".join(map(repr, r)) + "\n" for r in rows))
    return path


@pytest.fixture
def table(tmp_path: Path) -> Path:
    """A valid table of the small config (hand-made heave law)."""
    return write_grid_table(tmp_path / "grid.mcat", k=3, stable_law=True)


# ----------------------------------------------------------------- the error contract


def test_internal_error_is_one_line_exit_1_and_traceback_only_with_mca_debug(
    capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    import mca_server.commands.cue as cue_command

    def broken(_args: object) -> int:
        raise RuntimeError("boom")

    monkeypatch.setattr(cue_command, "run", broken)
    code, err = run_cli(capsys, "cue", "x.csv", "-o", "y.csv")
    lines = err.strip().splitlines()
    assert code == 1 and len(lines) == 1 and "Traceback" not in err
    assert lines[0].startswith("mca cue: internal error (a bug in mca")
    assert "RuntimeError: boom" in lines[0] and "MCA_DEBUG=1" in lines[0]
    monkeypatch.setenv("MCA_DEBUG", "1")
    code, err = run_cli(capsys, "cue", "x.csv", "-o", "y.csv")
    assert code == 1 and "Traceback" in err and err.strip().splitlines()[-1] == lines[0]


def test_bad_input_via_the_program_exits_2_with_one_line(tmp_path: Path) -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "mca_server", "cue", str(tmp_path / "missing.csv"), "-o",
         str(tmp_path / "out.csv")],
        capture_output=True, text=True, check=False, env={**os.environ, "MCA_DEBUG": ""},
    )  # fmt: skip
    assert proc.returncode == 2, proc.stderr
    assert "missing.csv" in one_error_line(proc.stderr, "cue")


# ----------------------------------------------------------------- 1. not UTF-8


def test_1_latin1_config_and_drive_are_one_line_naming_the_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    cfg = tmp_path / "latin1.toml"
    cfg.write_bytes(b"# r\xe9glage du simulateur\n[mpc]\nhorizon = 5\n")
    code, err = run_cli(capsys, "build", str(cfg), "-o", str(tmp_path / "t.mcat"))
    line = one_error_line(err, "build")
    assert code == 2 and "latin1.toml" in line and "not UTF-8" in line and "line 1" in line
    csv = tmp_path / "latin1.csv"
    csv.write_bytes(b"t,ax,ay,az,p,q,r,note\n0,0,0,9.81,0,0,0,caf\xe9\n")
    code, err = run_cli(capsys, "cue", str(csv), "-o", str(tmp_path / "o.csv"))
    line = one_error_line(err, "cue")
    assert code == 2 and "latin1.csv" in line and "not UTF-8" in line and "line 2" in line


# ----------------------------------------------------------------- 2. c_v, c_u > 0


@pytest.mark.parametrize("key", ["c_v", "c_u"])
def test_2_braking_factors_of_zero_are_refused_by_the_config(key: str) -> None:
    with pytest.raises(ConfigError, match=rf"'mpc\.{key}' = 0 is out of range \[0\.01, 10"):
        config_with("mpc", key, 0)
    assert getattr(config_with("mpc", key, 0.01).mpc, key) == 0.01


# ----------------------------------------------------------------- 3. memory of cue


def test_3_a_drive_too_long_for_memory_is_refused_before_allocating(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    csv = drive(tmp_path / "long.csv", [[0.0, 0, 0, 9.81, 0, 0, 0], [99999.0, 0, 0, 9.81, 0, 0, 0]])
    t0 = time.perf_counter()
    code, err = run_cli(capsys, "cue", str(csv), "-o", str(tmp_path / "o.csv"))
    line = one_error_line(err, "cue")
    assert code == 2 and "long.csv: " in line and "GiB" in line and "99999001 commands" in line
    assert time.perf_counter() - t0 < 30  # refused up front (gross bound, loaded machine)


def test_3_the_core_bounds_a_direct_run_by_the_same_memory(table: Path) -> None:
    # `mca cue` checks first; a direct `_core` caller meets the core's own check, same bound
    from mca_server.online import cue as cue_module

    assert cue_module.MAX_OUTPUT_BYTES == _core.Cueing.MAX_OUTPUT_BYTES == 4 << 30
    rows = np.array([[0.0, 0, 0, 9.81, 0, 0, 0], [99999.0, 0, 0, 9.81, 0, 0, 0]])
    cueing = _core.Cueing(str(table), "mpc", 1000.0, False)
    t0 = time.perf_counter()
    with pytest.raises(InputError, match=r"99999001 ticks would take 15199848152 bytes"):
        cueing.run(rows)
    with pytest.raises(InputError, match=r"ticks would take .* more than the 4294967296 bytes"):
        cueing.replay(10**12, np.zeros((0, 9)), [])
    assert time.perf_counter() - t0 < 10  # refused up front (gross bound, loaded machine)


# ----------------------------------------------------------------- 4. rejected samples


def test_4_a_drive_whose_every_sample_is_rejected_is_refused(table: Path) -> None:
    rows = np.array([[t, 0, 0, 500.0, 0, 0, 0] for t in (0.0, 0.01, 0.02)])
    with pytest.raises(InputError, match=r"no usable sample: 3 of 3 samples rejected \(3 out"):
        cue(CONFIG, rows, table=table)


def test_4_rejected_samples_are_counted_in_one_warning(
    tmp_path: Path, table: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    rows = [[t, 0, 0, 9.81, 0, 0, 0] for t in (0.0, 0.01, 0.02)] + [[0.03, 0, 0, 500.0, 0, 0, 0]]
    csv = drive(tmp_path / "some.csv", rows)
    out = tmp_path / "o.csv"
    code = cli.main(["cue", str(csv), "-o", str(out), "--config", str(CONFIG), "--table",
                     str(table)])  # fmt: skip
    err = capsys.readouterr().err
    assert code == 0 and out.exists()
    assert "mca cue: warning:" in err and "1 of 4 samples rejected (1 out of range" in err


# ----------------------------------------------------------------- 5. forged config


def test_5_both_readers_refuse_a_table_whose_embedded_limits_were_edited(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    raw_hash, producer, meta, payload = parts(valid_table(tmp_path / "ok.mcat"))
    same = tmp_path / "same.mcat"
    same.write_bytes(pack(raw_hash, producer, meta, payload))
    assert _core.Table(str(same)).config_hash == raw_hash.hex()  # repacking is faithful
    meta["config"]["translation"]["heave"]["velocity_m_s"] = 0.8  # the real limit is 0.5
    forged = tmp_path / "forged.mcat"
    forged.write_bytes(pack(raw_hash, producer, meta, payload))  # CRC right, hash left
    with pytest.raises(TableError, match="config hash mismatch"):
        _core.Table(str(forged))
    with pytest.raises(TableError, match="config hash mismatch"):
        Table.load(forged)
    csv = drive(tmp_path / "d.csv", [[0.0, 0, 0, 9.81, 0, 0, 0], [1.0, 0, 0, 9.81, 0, 0, 0]])
    code, err = run_cli(capsys, "cue", str(csv), "-o", str(tmp_path / "o.csv"), "--table",
                        str(forged))  # fmt: skip
    assert code == 2 and "config hash mismatch" in one_error_line(err, "cue")


def test_5_the_rust_hash_of_unusual_values_matches_python(tmp_path: Path) -> None:
    """Floats of every notation Python's repr uses and non-ASCII strings hash alike."""
    from mca_server.table import file_format as table_io
    from synthetic_table import grid_heave_table

    cfg = config.load(CONFIG).to_dict()
    cfg["service"]["log_dir"] = 'journaux/é😀\x7f"\\\n'
    cfg["mpc"]["c_u"] = 1e-05
    cfg["supervisor"]["max_specific_force_m_s2"] = 1.2345e16
    cfg["engine"]["spin_us"] = 0.1 + 0.2
    cfg["extra"] = {"big": 2**63 + 5, "neg": -7, "tiny": 5e-324, "list": [True, None, -0.0]}
    data = table_io.encode([grid_heave_table(k=2)], cfg, table_io.config_hash_of(cfg))
    path = tmp_path / "odd.mcat"
    path.write_bytes(data)
    assert _core.Table(str(path)).config_hash == table_io.config_hash_of(cfg)


# ----------------------------------------------------------------- 6. absurd tables


def test_6_absurd_shape_and_deep_nesting_are_table_errors(tmp_path: Path) -> None:
    raw_hash, producer, meta, payload = parts(valid_table(tmp_path / "ok.mcat"))
    meta["axes"][0]["arrays"]["active"]["shape"] = [2**70]
    huge = pack(raw_hash, producer, meta, payload)
    deep = pack(raw_hash, producer, b'{"producer":' + b"[" * 100_000 + b"]" * 100_000 + b"}",
                payload)  # fmt: skip
    for data in (huge, deep):
        with pytest.raises(TableError):
            Table.from_bytes(data)
        path = tmp_path / "bad.mcat"
        path.write_bytes(data)
        with pytest.raises(TableError):
            _core.Table(str(path))


# ----------------------------------------------------------------- 10. outputs first


def test_10_build_checks_its_output_before_the_work(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    t0 = time.perf_counter()
    code, err = run_cli(capsys, "build", str(CONFIG), "-o", str(tmp_path))
    assert code == 2 and "is a directory" in one_error_line(err, "build")
    code, err = run_cli(capsys, "build", str(CONFIG), "-o", str(tmp_path / "no" / "t.mcat"))
    assert code == 2 and "does not exist" in one_error_line(err, "build")
    assert time.perf_counter() - t0 < 10  # no build was run (gross bound)


# ----------------------------------------------------------------- 12. not a file


@pytest.mark.parametrize("reader", ["rust", "python"])
def test_12_a_fifo_or_a_device_is_refused_not_read(tmp_path: Path, reader: str) -> None:
    fifo = tmp_path / "table.mcat"
    os.mkfifo(fifo)
    load = "_core.Table(p)" if reader == "rust" else "Table.load(p)"
    code = (
        "import sys\nfrom mca_server import Table, _core\nfrom mca_server.errors import "
        f"TableError\nfor p in sys.argv[1:]:\n    try:\n        {load}\n"
        "    except TableError as e:\n        print(e)\n"
    )
    proc = subprocess.run([sys.executable, "-c", code, str(fifo), "/dev/zero"],
                          capture_output=True, text=True, timeout=60, check=False)  # fmt: skip
    assert proc.returncode == 0 and proc.stderr == "", proc.stderr
    lines = proc.stdout.splitlines()
    assert len(lines) == 2 and all("not a regular file" in line for line in lines), lines


@pytest.mark.parametrize("reader", ["rust", "python"])
def test_12_a_table_is_read_only_as_far_as_its_header_declares(
    tmp_path: Path, table: Path, reader: str
) -> None:
    # a valid table, sparsely extended to 15 GiB (under the 16 GiB bound): refused from its
    # header, unread; the child may map 3 GiB, so reading the file would fail there
    huge = tmp_path / "huge.mcat"
    huge.write_bytes(table.read_bytes())
    os.truncate(huge, 15 << 30)
    load = "_core.Table(p)" if reader == "rust" else "Table.load(p)"
    code = (
        "import resource, sys\nresource.setrlimit(resource.RLIMIT_AS, (3 << 30, 3 << 30))\n"
        "from mca_server import Table, _core\nfrom mca_server.errors import TableError\n"
        f"try:\n    {load.replace('p', 'sys.argv[1]')}\nexcept TableError as e:\n    print(e)\n"
    )
    proc = subprocess.run([sys.executable, "-c", code, str(huge)],
                          capture_output=True, text=True, timeout=60, check=False)  # fmt: skip
    assert proc.returncode == 0 and proc.stderr == "", proc.stderr
    line = proc.stdout.strip()
    assert str(huge) in line and "trailing bytes" in line and str(15 << 30) in line, line


# ----------------------------------------------------------------- 13. service.prefix


@pytest.mark.parametrize("prefix", ["a//b", "mca/", "/mca", "", "a/b", "m*", "m$", "m?", "m#",
                                    "a b", "@mca"])  # fmt: skip
def test_13_the_prefix_is_one_key_chunk_checked_by_the_config(prefix: str) -> None:
    with pytest.raises(ConfigError, match=r"'service\.prefix' = .* one zenoh key chunk"):
        config_with("service", "prefix", prefix)


def test_13_the_rule_is_in_the_key_doc_and_in_docs_config_md() -> None:
    doc = config.schema()["service"]["prefix"].doc
    assert "'/'" in doc and "'*'" in doc and "'#'" in doc
    text = (Path(__file__).parent.parent / "docs" / "config.md").read_text()
    assert doc in text


# ----------------------------------------------------------------- 14. long builds


def test_14_a_long_build_is_announced_with_an_estimate_before_it_starts(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    import mca_server.commands.build as build_command
    from mca_server.offline.build_estimate import (
        LONG_BUILD_S,
        S_PER_TREND_STEP2,
        estimate_build_s,
        long_build_warning,
    )

    assert long_build_warning(config.default()) is None  # the default builds in ~1 min
    seconds, laws = estimate_build_s(config.default())
    assert laws == 4 and 30 < seconds < LONG_BUILD_S  # surge and sway differ (braking, decay)
    # an axis's own horizon counts for its own law only (sway: a trend law, N² steps)
    own = config.loads(config.default_text() + "\n[cueing.sway]\nhorizon = 20\n")
    assert estimate_build_s(own) == (pytest.approx(seconds + S_PER_TREND_STEP2 * 300), 4)
    long_cfg = tmp_path / "long.toml"
    long_cfg.write_text(config.default_text().replace("horizon = 10 ", "horizon = 60 ") + NO_TREND)
    assert config.load(long_cfg).mpc.horizon == 60
    started: list[str] = []

    def fake_build(_cfg: object, output: Path, **_kw: object) -> None:
        started.append(capsys.readouterr().err)  # what was printed before the work
        output.write_bytes(b"x")

    monkeypatch.setattr(build_command, "build_to_file", fake_build)
    assert cli.main(["build", str(long_cfg), "-o", str(tmp_path / "t.mcat"), "--quiet"]) == 0
    assert len(started) == 1 and started[0].startswith("mca build: warning: horizon 60")
    assert "about 4 min" in started[0] and started[0].count("\n") == 1


def test_a_build_with_a_trend_parameter_is_announced_as_the_long_build_it_is() -> None:
    from mca_server.offline.build_estimate import estimate_build_s, long_build_warning

    text = config.default_text().replace("\nhorizon = 10 ", "\nhorizon = 15 ")
    trend = config.loads(text)  # the default's trend on surge and sway, a longer horizon
    seconds, laws = estimate_build_s(trend)
    assert laws == 4 and 120 < seconds < 180  # two 6-D laws at horizon 15: ~70 s each
    warning = long_build_warning(trend)
    assert warning is not None and "cueing.<surge|sway>.reference_trend_s > 0" in warning
    assert "about 2 min" in warning and "docs/fidelity.md" in warning
    short = config.loads(text.replace("\nhorizon = 15 ", "\nhorizon = 2 "))
    assert long_build_warning(short) is None


def test_a_bad_zenoh_config_fails_serve_in_one_line_before_a_table_is_built(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """``mca serve`` reads ``service.zenoh_config`` first: a typo there is one line naming the
    file, with zenoh's reason but not zenoh's source location, and no table is built."""
    cache = tmp_path / "cache"
    monkeypatch.setenv("MCA_CACHE_DIR", str(cache))
    (tmp_path / "z.json5").write_text('{ listen: { endpoints: ["tcp/127.0.0.1:0"] ,, } }')
    cfg = tmp_path / "c.toml"
    cfg.write_text(config.default_text() + '\n[service]\nzenoh_config = "z.json5"\n')
    code, err = run_cli(capsys, "serve", "--config", str(cfg))
    line = one_error_line(err, "serve")
    assert code == 2 and "z.json5" in line and "is invalid" in line
    assert ".rs:" not in line, line
    assert not cache.exists() or not any(cache.iterdir())


def test_a_busy_endpoint_fails_serve_in_one_line_without_zenoh_source_locations(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Found from outside: zenoh's reason for a listen endpoint in use nests the source
    location inside brackets (``… (os error 98) at …/tcp.rs:61.]``); the line drops it."""
    from service_helpers import service_table, write_config

    cfg = write_config(tmp_path, "busy")
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        code, err = run_cli(capsys, "serve", "--config", str(cfg), "--table",
                            str(service_table()), "--listen", f"tcp/127.0.0.1:{port}",
                            "--log", str(tmp_path / "busy.mcap"))  # fmt: skip
    line = one_error_line(err, "serve")
    assert code == 2 and "Address already in use" in line, line
    assert ".rs:" not in line and "/.cargo/" not in line, line
