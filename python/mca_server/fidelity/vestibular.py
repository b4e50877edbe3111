"""Vestibular models: what a driver perceives from specific force and angular rate.

Models (Laplace domain), with the values of Telban & Cardullo, "Motion Cueing Algorithm
Development: Human-Centered Linear and Nonlinear Approaches", NASA/CR-2005-213747 (2005):

* Otolith (specific force -> perceived specific force), per translational axis:
  ``K (tau_a s + 1) / ((tau_L s + 1)(tau_s s + 1))`` with ``K = 0.4``, ``tau_a = 13.2 s``,
  ``tau_L = 5.33 s``, ``tau_s = 0.66 s``. The DC gain is ``K``; the band gain
  ``K tau_a / tau_L`` (about 1).
* Semicircular canals (angular rate -> perceived angular rate), per rotational axis:
  ``K tau_a tau_L s^2 / ((tau_a s + 1)(tau_L s + 1)(tau_s s + 1))`` with the canal values
  used by Telban & Cardullo after Zacharias: ``tau_L = 5.73 s`` (long cupula time constant),
  ``tau_s = 0.005 s`` (short), ``tau_a = 80 s`` (adaptation) and ``K = 1`` (unit gain in
  the band 1/tau_L .. 1/tau_s, so the output is a rate estimate in rad/s).

Discretisation: exact zero-order hold (exact for inputs constant over each sample, which is
what the 1 kHz cueing output is). Both models have distinct real poles, so they are written
as a sum of first-order modes ``r_i / (s - p_i)`` (partial fractions) and each mode is
discretised exactly, ``w[k+1] = exp(p_i dt) w[k] + (exp(p_i dt) - 1)/p_i u[k]`` -- the same
as ``expm`` of the augmented state matrix, but well conditioned (``ModalZoh``). Filters start
in the steady state of the first sample, so a drive that starts at rest has no start-up
transient; the heave channel is filtered on ``fz - g``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy import signal

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Otolith:
    """Otolith model parameters (Telban & Cardullo 2005)."""

    gain: float = 0.4
    tau_a_s: float = 13.2
    tau_l_s: float = 5.33
    tau_s_s: float = 0.66

    def tf(self) -> tuple[FloatArray, FloatArray]:
        """Numerator and denominator polynomials in s (highest power first)."""
        num = self.gain * np.array([self.tau_a_s, 1.0])
        den = np.polymul([self.tau_l_s, 1.0], [self.tau_s_s, 1.0])
        return num.astype(np.float64), den.astype(np.float64)


@dataclass(frozen=True)
class Canal:
    """Semicircular-canal model parameters (Telban & Cardullo 2005, after Zacharias)."""

    gain: float = 1.0
    tau_a_s: float = 80.0
    tau_l_s: float = 5.73
    tau_s_s: float = 0.005

    def tf(self) -> tuple[FloatArray, FloatArray]:
        num = np.array([self.gain * self.tau_a_s * self.tau_l_s, 0.0, 0.0])
        den = np.polymul(np.polymul([self.tau_a_s, 1.0], [self.tau_l_s, 1.0]), [self.tau_s_s, 1.0])
        return num.astype(np.float64), den.astype(np.float64)


@dataclass(frozen=True)
class ModalZoh:
    """A strictly proper filter with distinct real poles, ZOH-discretised in modal form.

    ``H(s) = sum_i r_i / (s - p_i)``; each mode ``w' = p w + u`` is discretised exactly,
    ``w[k+1] = exp(p dt) w[k] + (exp(p dt) - 1) / p * u[k]``, and ``y[k] = sum_i r_i w_i[k]``.
    The modal (parallel first-order) form is well conditioned even with poles at 1/80 s and
    200 1/s at 1 kHz, where a direct-form polynomial would lose most digits.
    """

    poles: FloatArray
    residues: FloatArray
    lam: FloatArray
    gain: FloatArray

    @staticmethod
    def of(num: FloatArray, den: FloatArray, dt_s: float) -> ModalZoh:
        poles = np.roots(den)
        if np.any(np.abs(poles.imag) > 0) or len(set(np.round(poles.real, 12))) != len(poles):
            raise ValueError("ModalZoh needs distinct real poles")
        if len(num) >= len(den):
            raise ValueError("ModalZoh needs a strictly proper transfer function")
        p = poles.real.astype(np.float64)
        dden = np.polyder(den)
        r = np.polyval(num, p) / np.polyval(dden, p)  # residues N(p)/D'(p)
        lam = np.exp(p * dt_s)
        return ModalZoh(p, r.astype(np.float64), lam, ((lam - 1.0) / p).astype(np.float64))

    def apply(self, x: FloatArray) -> FloatArray:
        """Filter ``x`` from the steady state of ``x[0]`` (no start-up transient)."""
        y = np.zeros(len(x))
        for p, r, lam, g in zip(self.poles, self.residues, self.lam, self.gain, strict=True):
            w_ss = -x[0] / p
            w, _ = signal.lfilter([0.0, g], [1.0, -lam], x, zi=[w_ss])
            y += r * w
        return y


def otolith(f_m_s2: FloatArray, dt_s: float, model: Otolith | None = None) -> FloatArray:
    """Perceived specific force of one axis (m/s^2) from specific force sampled at ``dt_s``."""
    num, den = (model or Otolith()).tf()
    return ModalZoh.of(num, den, dt_s).apply(np.asarray(f_m_s2, dtype=np.float64))


def canal(w_rad_s: FloatArray, dt_s: float, model: Canal | None = None) -> FloatArray:
    """Perceived angular rate of one axis (rad/s) from angular rate sampled at ``dt_s``."""
    num, den = (model or Canal()).tf()
    return ModalZoh.of(num, den, dt_s).apply(np.asarray(w_rad_s, dtype=np.float64))
