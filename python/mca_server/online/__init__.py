"""Online cueing of whole drives through the Rust core."""
