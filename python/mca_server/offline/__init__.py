"""Offline: the MPC problem, the mp-QP solver, the point-location tree, verification and
the table builders."""
