"""Which table a server runs: the cached build of its config, or a given file that must
match the config."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from mca_server.config import Config
from mca_server.errors import ConfigError


def check_table_matches(cfg: Config, table_path: Path) -> None:
    """The core takes its limits, tuning and supervisor settings from the table's config:
    refuse a table built for other settings than ``cfg`` (``service``/``engine`` aside)."""
    from mca_server.table import file_format as table_io

    _header, table_cfg, _axes = table_io.read(table_path)
    ours = cfg.to_dict()
    diffs: list[str] = []

    def walk(a: Any, b: Any, where: str) -> None:
        if isinstance(a, dict) and isinstance(b, dict):
            for k in sorted(set(a) | set(b)):
                walk(a.get(k), b.get(k), f"{where}.{k}" if where else k)
        elif a != b:
            diffs.append(f"{where} = {b!r} in the table, {a!r} in the config")

    for section in ours:
        if section not in ("service", "engine"):
            walk(ours[section], table_cfg.get(section), section)
    if diffs:
        shown = "; ".join(diffs[:4]) + (f" (+{len(diffs) - 4} more)" if len(diffs) > 4 else "")
        raise ConfigError(
            f"table '{table_path}' was built for another config: {shown}. Rebuild it "
            f"(mca build {cfg.source} -o T.mcat) or omit --table to use the cached build"
        )


def cached_table_for(cfg: Config) -> Path:
    """The cached table of ``cfg``: one build serves every rig, because the core does not
    use the ``service`` and ``engine`` sections (they are reset to the defaults here)."""
    import dataclasses

    from mca_server import config as config_mod
    from mca_server.offline.table_builder import cached_table_path

    base = config_mod.default()
    return cached_table_path(
        dataclasses.replace(cfg, service=base.service, engine=base.engine), progress=True
    )
