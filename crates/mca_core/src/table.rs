//! Loading and validation of `.mcat` region tables (see docs/table-format.md).
