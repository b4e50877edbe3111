"""Platform kinematics: hexapod inverse kinematics and workspace limits (docs/hexapod.md)."""
