"""The table's array schema is written once per language: the Rust reader's
(``crates/mca_core/src/table/arrays.rs``, exported as ``_core.TABLE_ARRAYS``) and the Python
reader's (``mca_server.table.axis``). They must agree name for name, dtype for dtype, in
file order, and on which arrays may be absent."""

from mca_server import _core
from mca_server.table.axis import ARRAY_FIELDS, OPTIONAL_ARRAYS


def test_rust_and_python_list_the_same_arrays_in_the_same_order() -> None:
    rust = [(name, dtype) for name, dtype, _ in _core.TABLE_ARRAYS]
    assert rust == list(ARRAY_FIELDS)


def test_rust_and_python_agree_on_the_optional_arrays() -> None:
    rust_optional = {name for name, _, required in _core.TABLE_ARRAYS if not required}
    assert rust_optional == set(OPTIONAL_ARRAYS)
    assert rust_optional  # the schema has a later-minor array (format 1.1)
    assert all(isinstance(required, bool) for _, _, required in _core.TABLE_ARRAYS)
