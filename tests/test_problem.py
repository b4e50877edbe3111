"""Formulation: the condensed mp-QP reproduces the model, cost and constraints of eq. (16)."""

from __future__ import annotations

import numpy as np
import pytest

from fidelity_helpers import NO_TREND
from mca_server import config
from mca_server.errors import BuildError
from mca_server.offline.problem import build_problem

# The 5-D formulation of eq. (16): the default without its trend parameter (the trend's
# 6-D θ is tested in tests/test_reference_trend.py).
CFG = config.loads(config.default_text() + NO_TREND)


def _simulate(p, cfg, axis, theta, z):
    """Direct simulation of the model with move blocking: states x_0..x_N and moves u_k."""
    dt = p.sample_time_s
    n_u = p.n_u
    n_x = p.n_theta - 1
    x = [theta[:n_x].copy()]
    moves = []
    for k in range(p.horizon):
        j = min(k, p.control_horizon - 1)
        u = z[j * n_u : (j + 1) * n_u]
        moves.append(u)
        nxt = x[-1].copy()
        for d in range(n_u):  # each DOF is a double integrator [pos, vel]
            pos, vel = x[-1][2 * d], x[-1][2 * d + 1]
            nxt[2 * d] = pos + dt * vel + 0.5 * dt * dt * u[d]
            nxt[2 * d + 1] = vel + dt * u[d]
        x.append(nxt)
    return x, moves


@pytest.mark.parametrize("axis", ["surge", "sway", "heave", "yaw"])
def test_shapes_names_and_box(axis):
    p = build_problem(CFG, axis)
    n = 5 if axis in ("surge", "sway") else 3
    assert p.n_theta == n and p.n_z == p.n_u * CFG.mpc.control_horizon
    assert p.H.shape == (p.n_z, p.n_z) and p.F.shape == (p.n_z, n)
    assert p.A.shape[1] == p.n_z and p.S.shape == (p.A.shape[0], n)
    assert len(p.constraint_labels) == p.A.shape[0]
    assert np.allclose(p.H, p.H.T) and np.linalg.eigvalsh(p.H).min() > 0
    assert np.allclose(p.theta_min, -p.theta_max)
    assert np.allclose(np.linalg.norm(p.A, axis=1), 1.0)
    if n == 5:
        assert p.parameter_names == ["pos_m", "vel_m_s", "tilt_rad", "tilt_rate_rad_s", "ref_m_s2"]
        assert p.input_names == ["lin_acc_m_s2", "tilt_acc_rad_s2"]
        lim = CFG.rotation["pitch" if axis == "surge" else "roll"]
        assert p.theta_max[2] == pytest.approx(lim.angle_rad)
        assert p.tilt_sign == (-1.0 if axis == "surge" else 1.0)
    # no two rows with the same (A, S): duplicates were removed
    keys = {tuple(np.round(np.concatenate([a, s]), 9)) for a, s in zip(p.A, p.S, strict=True)}
    assert len(keys) == p.A.shape[0]


@pytest.mark.parametrize("axis", ["surge", "heave", "yaw"])
def test_constraint_rows_match_simulation(axis):
    p = build_problem(CFG, axis)
    cue = CFG.cueing[axis]
    rng = np.random.default_rng(3)
    for _ in range(20):
        theta = rng.uniform(p.theta_min, p.theta_max)
        z = rng.normal(size=p.n_z)
        x, moves = _simulate(p, CFG, axis, theta, z)
        value = p.A @ z - p.S @ theta  # = e(z, θ)/‖row‖ for "e <= limit" rows
        for i, label in enumerate(p.constraint_labels):
            name, rest = label.split("[k=")
            k = int(rest.split("]")[0])
            sign = 1.0 if label.endswith("]<=") else -1.0
            comp = {"pos": 0, "vel": 1, "tilt": 2, "tilt_rate": 3}
            if name in comp:
                e = x[k][comp[name]]
            elif name == "acc":
                e = moves[k][0]
            elif name == "tilt_acc":
                e = moves[k][1]
            else:  # braking condition eq. (12)
                ip, t_s = (
                    (0, cue.braking_time_s) if name == "brake" else (2, cue.tilt_braking_time_s)
                )
                e = (
                    x[k][ip]
                    + CFG.mpc.c_v * t_s * x[k][ip + 1]
                    + CFG.mpc.c_u * 0.5 * t_s * t_s * moves[k][ip // 2]
                )
            limit = {"pos": p.theta_max[0], "vel": p.theta_max[1]}.get(name)
            if limit is None:
                limit = {
                    "tilt": p.theta_max[2] if p.n_theta == 5 else 0,
                    "tilt_rate": p.theta_max[3] if p.n_theta == 5 else 0,
                    "brake": p.theta_max[0],
                    "tilt_brake": p.theta_max[2] if p.n_theta == 5 else 0,
                    "acc": p.input_scale[0],
                    "tilt_acc": p.input_scale[-1],
                }[name]
            assert sign * e * (p.b[i] / limit) == pytest.approx(value[i], abs=1e-9), label


@pytest.mark.parametrize("axis", ["surge", "sway", "heave", "yaw"])
def test_cost_matches_eq16(axis):
    p = build_problem(CFG, axis)
    w = CFG.cueing[axis].weights
    g = CFG.mpc.gravity_m_s2
    rng = np.random.default_rng(4)

    decay = CFG.cueing[axis].reference_decay  # the default predicts r_k = decay^k r_0
    assert decay == (0.9 if axis == "sway" else 1.0)

    def direct(theta, z):
        x, moves = _simulate(p, CFG, axis, theta, z)
        j = 0.0
        for k in range(p.horizon):
            ref = theta[-1] * decay**k
            if axis == "yaw":
                err = x[k + 1][1] - ref
            elif p.n_theta == 5:
                err = moves[k][0] + g * x[k][2] - ref
            else:
                err = moves[k][0] - ref
            j += w.specific_force * err**2 + w.lin_acc * moves[k][0] ** 2
            if p.n_theta == 5:
                j += w.tilt_acc * moves[k][1] ** 2
        for k in range(1, p.horizon + 1):
            j += w.position * x[k][0] ** 2 + w.velocity * x[k][1] ** 2
            if p.n_theta == 5:
                j += w.tilt * x[k][2] ** 2 + w.tilt_rate * x[k][3] ** 2
        return j

    for _ in range(10):
        theta = rng.uniform(p.theta_min, p.theta_max)
        z1, z2 = rng.normal(size=p.n_z), rng.normal(size=p.n_z)
        q = p.F @ theta + p.f
        cond1 = 0.5 * z1 @ p.H @ z1 + q @ z1
        cond2 = 0.5 * z2 @ p.H @ z2 + q @ z2
        assert cond1 - cond2 == pytest.approx(direct(theta, z1) - direct(theta, z2), rel=1e-9)


def test_the_reference_predictor_changes_only_the_reference_coupling():
    def with_decay(d: float) -> config.Config:
        return config.loads(config.default_text() + f"\n[cueing.heave]\nreference_decay = {d}\n")

    # the seed's constant reference, written out, is the config it was without the key
    assert with_decay(1.0).hash == config.default().hash
    assert "reference_decay" not in with_decay(1.0).to_dict()["cueing"]["heave"]
    const, fading = build_problem(with_decay(1.0), "heave"), build_problem(with_decay(0.5), "heave")
    for name in ("H", "A", "b", "S", "theta_min", "theta_max"):
        assert np.array_equal(getattr(const, name), getattr(fading, name)), name
    assert np.array_equal(const.F[:, :-1], fading.F[:, :-1])
    # ∂q/∂ref = -2 w_sf Σ_k d^k ∂a_k/∂z: move 0 is step 0 only, the blocked move the rest
    w = CFG.cueing["heave"].weights.specific_force
    n = CFG.mpc.horizon
    assert const.F[:, -1] == pytest.approx([-2 * w, -2 * w * (n - 1)])
    assert fading.F[:, -1] == pytest.approx([-2 * w, -2 * w * sum(0.5**k for k in range(1, n))])
    with pytest.raises(config.ConfigError, match=r"cueing\.heave\.reference_decay"):
        with_decay(1.5)


def test_non_mpc_axis_is_an_error():
    text = config.default_text() + '\n[cueing.heave]\nmodel = "washout"\n'
    cfg = config.loads(text)
    with pytest.raises(BuildError, match="heave"):
        build_problem(cfg, "heave")
