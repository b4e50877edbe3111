"""The public Python view of a region table file (contract).

table = mca_server.Table.load("table.mcat")
table.axes                      # ["surge", "sway", "heave", "yaw"]
law = table.axis("sway")        # an AxisTable
law.mpqp["H"], law.parameter_names, law.input_names, law.n_regions
law.evaluate(theta)             # first move u*(θ), or None where the QP is infeasible
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mca_server.config import Config
from mca_server.errors import TableError
from mca_server.table import file_format as table_io
from mca_server.table.axis import AxisTable


@dataclass(frozen=True)
class Table:
    """A loaded, fully checked ``.mcat`` table: every axis, its config and provenance."""

    header: table_io.TableHeader
    config: dict[str, Any]  # the resolved config the table was built from (SI, radians)
    axis_tables: tuple[AxisTable, ...]
    path: Path | None = None

    @classmethod
    def load(cls, path: str | Path, *, expect_config: Config | None = None) -> Table:
        """Load and check a table file; with ``expect_config`` also require its config hash."""
        header, config, axes = table_io.read(path)
        table = cls(header, config, tuple(axes), Path(path))
        if expect_config is not None:
            table.require_config(expect_config)
        return table

    @classmethod
    def from_bytes(cls, data: bytes, *, expect_config: Config | None = None) -> Table:
        header, config, axes = table_io.read_bytes(data)
        table = cls(header, config, tuple(axes))
        if expect_config is not None:
            table.require_config(expect_config)
        return table

    def require_config(self, cfg: Config) -> None:
        """Raise ``TableError`` unless this table was built from ``cfg``."""
        if cfg.hash != self.config_hash:
            where = f"table '{self.path}'" if self.path else "table"
            raise TableError(
                f"{where} was built from config {self.config_hash[:12]}…, not from "
                f"'{cfg.source}' ({cfg.hash[:12]}…); rebuild it with `mca build`"
            )

    @property
    def axes(self) -> list[str]:
        """Names of the axes in the table, in file order."""
        return [a.name for a in self.axis_tables]

    def axis(self, name: str) -> AxisTable:
        """The explicit law of one axis; ``TableError`` listing the axes if there is none."""
        for a in self.axis_tables:
            if a.name == name:
                return a
        raise TableError(f"no axis '{name}' in the table (axes: {', '.join(self.axes)})")

    @property
    def config_hash(self) -> str:
        """SHA-256 (hex) of the resolved config, as ``Config.hash``."""
        return self.header.config_hash

    @property
    def producer(self) -> str:
        """Who wrote the file, e.g. ``mca 0.1.0``."""
        return self.header.producer

    @property
    def format_version(self) -> tuple[int, int]:
        return (self.header.format_major, self.header.format_minor)

    def __repr__(self) -> str:
        return (
            f"Table(path={str(self.path)!r}, axes={self.axes}, producer={self.producer!r}, "
            f"config_hash={self.config_hash[:12]!r})"
        )
