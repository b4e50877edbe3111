"""The tuned classical washout: its parameter file, the config it gives, and its table file.

``mca tune --washout`` (``fidelity.washout_tuning``) writes a TOML file of ``[washout.<axis>]``
sections (the keys of ``config_keys.WASHOUT``, same units as a config file). The packaged
file ``defaults/washout_tuned.toml`` is the one tuned on the drive library's tuning set
with the default platform; ``mca evaluate`` and ``mca report`` show the washout with these
parameters (algorithm ``washout_tuned``) beside the Table 1 washout of the config.

The washout runs in the core from a table file that carries the config, but it reads no
region of it: ``twin_table`` writes the table of a config that differs from another only
in ``washout`` keys by re-labelling that config's table (no new mp-QP build).
"""

from __future__ import annotations

import dataclasses
import json
import math
import tomllib
from collections.abc import Mapping
from importlib import resources
from pathlib import Path
from typing import Any

from mca_server import config_keys as keys
from mca_server.config import Config, Washout
from mca_server.errors import ConfigError

#: The packaged tuned-washout file (regenerate: see docs/fidelity.md, "Tuned washout").
PACKAGED = "defaults/washout_tuned.toml"


def packaged_text() -> str:
    return resources.files("mca_server").joinpath(PACKAGED).read_text("utf-8")


def parse(text: str, source: str) -> dict[str, dict[str, float]]:
    """``{axis: {key: value}}`` of a tuned-washout file; ConfigError names file and key."""
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{source}: invalid TOML: {exc}") from None
    extra = sorted(set(doc) - {"washout"})
    if extra:
        raise ConfigError(f"{source}: only [washout.<axis>] sections allowed, found {extra}")
    sections = doc.get("washout", {})
    out: dict[str, dict[str, float]] = {}
    for axis, sec in sections.items():
        if axis not in keys.CUEING_AXES or not isinstance(sec, Mapping):
            raise ConfigError(f"{source}: 'washout.{axis}' is not a cueing axis section")
        vals: dict[str, float] = {}
        for k, v in sec.items():
            key = keys.WASHOUT.get(k)
            where = f"{source}: 'washout.{axis}.{k}'"
            if key is None:
                raise ConfigError(f"{where}: unknown key (known: {', '.join(keys.WASHOUT)})")
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise ConfigError(f"{where} must be a finite number, got {v!r}")
            assert key.lo is not None and key.hi is not None
            if not key.lo <= v <= key.hi:
                raise ConfigError(f"{where} = {v} is outside [{key.lo}, {key.hi}]")
            vals[k] = float(v)
        out[axis] = vals
    return out


def load(path: str | Path | None = None) -> dict[str, dict[str, float]]:
    """The parameters of a tuned-washout file (default: the packaged one)."""
    if path is None:
        return parse(packaged_text(), f"<{PACKAGED}>")
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(f"cannot read tuned washout '{p}': {exc.strerror}") from None
    return parse(text, str(p))


def with_washout(cfg: Config, params: Mapping[str, Mapping[str, float]]) -> Config:
    """``cfg`` with the washout keys of ``params`` replaced (others kept)."""
    washout = dict(cfg.washout)
    for axis, vals in params.items():
        washout[axis] = dataclasses.replace(washout[axis], **dict(vals))
    return dataclasses.replace(cfg, washout=washout, source=f"{cfg.source} + tuned washout")


def tuned_config(cfg: Config, path: str | Path | None = None) -> Config:
    """``cfg`` with the tuned washout of ``path`` (default: the packaged file)."""
    return with_washout(cfg, load(path))


def to_toml(params: Mapping[str, Washout | Mapping[str, float]], header: str) -> str:
    """A tuned-washout file: ``header`` lines as comments, then one section per axis."""
    lines = [f"# {h}".rstrip() for h in header.splitlines()]
    for axis, p in params.items():
        vals: Mapping[str, Any] = dataclasses.asdict(p) if isinstance(p, Washout) else p
        lines += ["", f"[washout.{axis}]"]
        lines += [f"{k} = {float(v):.6g}" for k, v in vals.items()]
    return "\n".join(lines) + "\n"


def _without_washout(cfg: Config) -> dict[str, Any]:
    d = cfg.to_dict()
    d.pop("washout")
    return d


def twin_table(cfg: Config, twin_path: Path, dest: Path) -> Path:
    """Write at ``dest`` the table of ``cfg`` from the table at ``twin_path``, which was
    built from a config that differs from ``cfg`` in washout keys only (checked)."""
    from mca_server.offline.table_builder import write_atomic
    from mca_server.table import file_format as table_io

    _, twin_cfg, axes = table_io.read(twin_path)
    twin = {k: v for k, v in twin_cfg.items() if k != "washout"}
    if twin != json.loads(json.dumps(_without_washout(cfg))):
        raise ConfigError(
            f"table '{twin_path}' was built from a config that differs from '{cfg.source}' "
            "in more than washout keys"
        )
    write_atomic(dest, table_io.write_bytes(axes, cfg))
    return dest


def cached_table(cfg: Config, base: Config) -> Path:
    """The cached table of ``cfg`` (which differs from ``base`` in washout keys only),
    written from ``base``'s cached table if it is not there yet."""
    from mca_server.offline.table_builder import cache_dir, cached_table_path

    if _without_washout(cfg) != _without_washout(base):
        raise ConfigError(f"'{cfg.source}' differs from '{base.source}' in more than washout keys")
    dest = cache_dir() / f"{cfg.hash}.mcat"
    if dest.exists():
        return cached_table_path(cfg)  # checks the entry (rebuilds a bad one)
    return twin_table(cfg, cached_table_path(base), dest)
