"""The wire protocol v1: CDR messages, key expressions, QoS (docs/protocol.md)."""
