"""Fixed-step integration of the car model: classical 4th-order Runge-Kutta.

The command (coil currents) is held constant over each step (zero-order hold) and the road is
sampled at the step's start, middle and end. The z dynamics of the Bouc-Wen damper are stiff:
the local rate is about (gamma+beta)*n*z_sat*|u| ~ 4500*|u| 1/s (u the internal slip rate, close
to the stroke rate), so RK4 stays stable while dt*4500*|u| < 2.8, i.e. |u| < 2.5 m/s at the
default step of 0.25 ms. See docs/model.md for the measured error.
"""

from __future__ import annotations

import numba
import numpy as np

from sim_plant.physics.model import N_OUT, N_STATE, derivative, outputs

DEFAULT_DT_S = 2.5e-4


@numba.njit(cache=True)
def rk4_step(x, cmd, xr0, xr_half, xr1, p, h, work):
    """One RK4 step in place. ``work`` is a (6, N_STATE) scratch array."""
    k1 = work[0]
    k2 = work[1]
    k3 = work[2]
    k4 = work[3]
    xt = work[4]
    aux = work[5]
    derivative(x, cmd, xr0, p, k1, aux)
    for j in range(N_STATE):
        xt[j] = x[j] + 0.5 * h * k1[j]
    derivative(xt, cmd, xr_half, p, k2, aux)
    for j in range(N_STATE):
        xt[j] = x[j] + 0.5 * h * k2[j]
    derivative(xt, cmd, xr_half, p, k3, aux)
    for j in range(N_STATE):
        xt[j] = x[j] + h * k3[j]
    derivative(xt, cmd, xr1, p, k4, aux)
    for j in range(N_STATE):
        x[j] += h / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j])


@numba.njit(cache=True)
def integrate_hold(x, cmd, xr, p, h, n_steps, rec_every, rec_phase, cols, out, n_rec):
    """Advance ``x`` in place by ``n_steps`` RK4 steps of ``h`` holding ``cmd``.

    ``xr`` has shape (2*n_steps+1, 4): the road at every half step from the start. After step j
    (1-based) the outputs are recorded into out[n_rec] (only the output indices ``cols``) when
    (rec_phase + j) % rec_every == 0. Returns the new number of records, or -1 if the state
    became non-finite (the step is too large for this excitation).
    """
    work = np.empty((6, N_STATE))
    full = np.empty(N_OUT)
    for j in range(n_steps):
        rk4_step(x, cmd, xr[2 * j], xr[2 * j + 1], xr[2 * j + 2], p, h, work)
        if not np.isfinite(x[0]):
            return -1
        if (rec_phase + j + 1) % rec_every == 0:
            outputs(x, cmd, xr[2 * j + 2], p, full)
            for c in range(cols.shape[0]):
                out[n_rec, c] = full[cols[c]]
            n_rec += 1
    return n_rec


def rk4_reference_step(x, cmd, xr0, xr_half, xr1, p, h):
    """The same RK4 step in plain Python (uncompiled derivative): the per-step baseline."""
    f = derivative.py_func
    aux = np.empty(8)
    k1 = np.empty(N_STATE)
    k2 = np.empty(N_STATE)
    k3 = np.empty(N_STATE)
    k4 = np.empty(N_STATE)
    f(x, cmd, xr0, p, k1, aux)
    f(x + 0.5 * h * k1, cmd, xr_half, p, k2, aux)
    f(x + 0.5 * h * k2, cmd, xr_half, p, k3, aux)
    f(x + h * k3, cmd, xr1, p, k4, aux)
    return x + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
