"""The region table: its file format (``file_format``), its checks (``check``), one axis's
arrays (``axis``) and the public Python view (``Table``, contract of DESIGN.md §3)."""

from mca_server.table.view import Table

__all__ = ["Table"]
