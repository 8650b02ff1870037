"""Equations of motion of the 7-DOF car with four modified Bouc-Wen MR dampers (model.md).

Pure functions on flat float64 arrays, compiled with numba; the same source runs uncompiled
through ``derivative.py_func`` (the readable reference and the plain-Python baseline).

State vector (``N_STATE`` = 26), displacements from static equilibrium, positive up:
  0 x_g, 1 theta, 2 phi, 3..6 x_u1..4,  7 v_g, 8 theta', 9 phi', 10..13 v_u1..4,
  14..17 y_1..4, 18..21 z_1..4 (Bouc-Wen internal states), 22..25 coil current (lagged driver).
Corners: 1 FL, 2 FR, 3 RL, 4 RR. x_s_i = x_g + pitch_arm_i*theta + roll_arm_i*phi with
pitch_arm = (-a, -a, b, b) and roll_arm = (l_l, -l_r, l_l, -l_r).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from sim_plant.physics.params import DamperParams, DriverParams, VehicleParams

N_STATE = 26
SUSPENSIONS = ("passive", "mr")

# --- layout of the packed parameter vector -------------------------------------------------
P_M, P_ITH, P_IPHI = 0, 1, 2
P_MU, P_KT, P_KS, P_CS, P_PX, P_PY = 3, 7, 11, 15, 19, 23  # four entries each
P_MR = 27
(P_GAMMA, P_BETA, P_ALPHA, P_C0, P_C1, P_K0, P_K1, P_K2, P_N, P_A, P_X0, P_A2, P_I0) = range(28, 41)
P_TAU, P_SAT, P_IMAX, P_COFF = 41, 42, 43, 44
N_PARAM = 45

# --- layout of the output vector (see OUTPUT_COLUMNS) ----------------------------------------
OUTPUT_COLUMNS = (
    ["a_g", "a_theta", "a_phi"]
    + [f"a_u{k}" for k in range(1, 5)]
    + [f"F_t{k}" for k in range(1, 5)]
    + [f"i_{k}" for k in range(1, 5)]
    + ["x_g", "theta", "phi", "v_g"]
    + [f"x_u{k}" for k in range(1, 5)]
    + [f"stroke_{k}" for k in range(1, 5)]
    + [f"F_d{k}" for k in range(1, 5)]
    + [f"v_s{k}" for k in range(1, 5)]
    + [f"v_u{k}" for k in range(1, 5)]
    + [f"a_s{k}" for k in range(1, 5)]
    + [f"x_r{k}" for k in range(1, 5)]
)
N_OUT = len(OUTPUT_COLUMNS)
OUT_INDEX = {name: k for k, name in enumerate(OUTPUT_COLUMNS)}


def pack_params(
    vehicle: VehicleParams, damper: DamperParams, driver: DriverParams, suspension: str
) -> np.ndarray:
    """Flatten the three parameter sets into the vector the kernels read."""
    if suspension not in SUSPENSIONS:
        raise ValueError(f"unknown suspension {suspension!r}; choose one of {', '.join(SUSPENSIONS)}")
    p = np.zeros(N_PARAM)
    p[P_M], p[P_ITH], p[P_IPHI] = vehicle.mass_body_kg, vehicle.inertia_pitch_kgm2, vehicle.inertia_roll_kgm2
    p[P_MU : P_MU + 4] = vehicle.mass_wheel_kg()
    p[P_KT : P_KT + 4] = vehicle.k_tyre_npm
    p[P_KS : P_KS + 4] = vehicle.k_susp_npm()
    p[P_CS : P_CS + 4] = vehicle.c_susp_nspm if suspension == "passive" else 0.0
    p[P_PX : P_PX + 4] = vehicle.pitch_arm_m()
    p[P_PY : P_PY + 4] = vehicle.roll_arm_m()
    p[P_MR] = 1.0 if suspension == "mr" else 0.0
    d = damper
    p[P_GAMMA : P_I0 + 1] = (
        d.gamma,
        d.beta,
        d.alpha_npm,
        d.c0_nspm,
        d.c1_nspm,
        d.k0_npm,
        d.k1_npm,
        d.k2,
        d.n,
        d.A,
        d.x0_m,
        d.a2_per_a,
        d.i0_a,
    )
    p[P_TAU] = driver.time_constant_s
    p[P_SAT] = 1.0 if driver.saturate else 0.0
    p[P_IMAX] = driver.i_max_a
    p[P_COFF] = d.k2 / (1.0 + math.exp(-d.a2_per_a * d.i0_a))
    return p


@numba.njit(cache=True)
def coil_input(cmd, p):
    """Command as seen by the coil: clamped to [0, i_max] if the driver saturates."""
    if p[P_SAT] > 0.0:
        if cmd < 0.0:
            return 0.0
        if cmd > p[P_IMAX]:
            return p[P_IMAX]
    return cmd


@numba.njit(cache=True)
def current_factor(i, p):
    """C(i) = 1 + k2/(1+exp(-a2 (i+I0))) - k2/(1+exp(-a2 I0)) (Eq. 3)."""
    return 1.0 + p[P_K2] / (1.0 + math.exp(-p[P_A2] * (i + p[P_I0]))) - p[P_COFF]


@numba.njit(cache=True)
def derivative(x, cmd, xr, p, dx, aux):
    """dx = f(x, cmd, x_r; p). ``cmd``: four commanded currents (A), held; ``xr``: four road
    displacements (m). ``aux`` receives the damper force F_d (MR force, or c_s*v when passive)
    of each corner in aux[0:4] and the coil current in aux[4:8]."""
    mr = p[P_MR] > 0.0
    tau = p[P_TAU]
    c0, c1, alpha, k0 = p[P_C0], p[P_C1], p[P_ALPHA], p[P_K0]
    gamma, beta, A, n = p[P_GAMMA], p[P_BETA], p[P_A], p[P_N]
    sum_f = 0.0
    sum_px = 0.0
    sum_py = 0.0
    for k in range(4):
        px = p[P_PX + k]
        py = p[P_PY + k]
        xs = x[0] + px * x[1] + py * x[2]
        vs = x[7] + px * x[8] + py * x[9]
        s = xs - x[3 + k]
        v = vs - x[10 + k]
        f_d = p[P_CS + k] * v
        i_in = coil_input(cmd[k], p)
        if tau > 0.0:
            i_coil = x[22 + k]
            dx[22 + k] = (i_in - i_coil) / tau
        else:
            i_coil = i_in
            dx[22 + k] = 0.0
        if mr:
            y = x[14 + k]
            z = x[18 + k]
            ydot = (alpha * z + c0 * v + k0 * (s - y)) / (c0 + c1)
            u = v - ydot
            az = abs(z)
            if n == 2.0:
                zn1 = z * az
                zn = z * z
            else:
                zn1 = z * az ** (n - 1.0)
                zn = az**n
            dx[14 + k] = ydot
            dx[18 + k] = -gamma * abs(u) * zn1 - beta * u * zn + A * u
            f_d = current_factor(i_coil, p) * (c1 * ydot + p[P_K1] * (s - p[P_X0]))
        else:
            dx[14 + k] = 0.0
            dx[18 + k] = 0.0
        f = p[P_KS + k] * s + f_d
        dx[3 + k] = x[10 + k]
        dx[10 + k] = (f - p[P_KT + k] * (x[3 + k] - xr[k])) / p[P_MU + k]
        sum_f += f
        sum_px += px * f
        sum_py += py * f
        aux[k] = f_d
        aux[4 + k] = i_coil
    dx[0] = x[7]
    dx[1] = x[8]
    dx[2] = x[9]
    dx[7] = -sum_f / p[P_M]
    dx[8] = -sum_px / p[P_ITH]
    dx[9] = -sum_py / p[P_IPHI]


@numba.njit(cache=True)
def outputs(x, cmd, xr, p, out):
    """Fill ``out`` (layout OUTPUT_COLUMNS) at state x with the held command and road xr."""
    dx = np.empty(N_STATE)
    aux = np.empty(8)
    derivative(x, cmd, xr, p, dx, aux)
    out[0] = dx[7]
    out[1] = dx[8]
    out[2] = dx[9]
    out[15] = x[0]
    out[16] = x[1]
    out[17] = x[2]
    out[18] = x[7]
    for k in range(4):
        px = p[P_PX + k]
        py = p[P_PY + k]
        out[3 + k] = dx[10 + k]
        out[7 + k] = p[P_KT + k] * (x[3 + k] - xr[k])
        out[11 + k] = aux[4 + k]
        out[19 + k] = x[3 + k]
        out[23 + k] = x[0] + px * x[1] + py * x[2] - x[3 + k]
        out[27 + k] = aux[k]
        out[31 + k] = x[7] + px * x[8] + py * x[9]
        out[35 + k] = x[10 + k]
        out[39 + k] = dx[7] + px * dx[8] + py * dx[9]
        out[43 + k] = xr[k]


@numba.njit(cache=True)
def corner_velocities(x, p, v_body, v_wheel):
    """Absolute vertical velocity of the body at each corner and of each wheel."""
    for k in range(4):
        v_body[k] = x[7] + p[P_PX + k] * x[8] + p[P_PY + k] * x[9]
        v_wheel[k] = x[10 + k]


def static_state(
    vehicle: VehicleParams, damper: DamperParams, suspension: str, current_a: float = 0.0
) -> np.ndarray:
    """Equilibrium on a flat road at constant current.

    Zero for the passive car. The MR damper's accumulator term k1*(x - x0) pushes with
    C(i)*k1*(-x0) (about 6 N at 0 A) at zero stroke, so the MR car rests with the body a little
    (about 0.3 mm) lower; this returns that rest state (y = stroke, z = 0), so that a run
    on a flat road stays still.
    """
    x = np.zeros(N_STATE)
    if suspension != "mr":
        return x
    p = pack_params(vehicle, damper, DriverParams(), suspension)
    c = damper.current_factor(current_a)
    kt = p[P_KT : P_KT + 4]
    ks = p[P_KS : P_KS + 4] + c * damper.k1_npm
    f0 = c * damper.k1_npm * damper.x0_m
    # unknowns q = (x_g, theta, phi, x_u1..4); stroke_i = B_i . q ; force_i = ks_i*stroke_i - f0
    B = np.zeros((4, 7))
    B[:, 0] = 1.0
    B[:, 1] = p[P_PX : P_PX + 4]
    B[:, 2] = p[P_PY : P_PY + 4]
    B[:, 3:] = -np.eye(4)
    Kf = ks[:, None] * B  # force_i = Kf_i . q - f0
    K = np.zeros((7, 7))
    rhs = np.zeros(7)
    K[0] = Kf.sum(axis=0)
    K[1] = (p[P_PX : P_PX + 4, None] * Kf).sum(axis=0)
    K[2] = (p[P_PY : P_PY + 4, None] * Kf).sum(axis=0)
    rhs[0] = 4 * f0
    rhs[1] = f0 * p[P_PX : P_PX + 4].sum()
    rhs[2] = f0 * p[P_PY : P_PY + 4].sum()
    K[3:] = -Kf
    K[3:, 3:] += np.diag(kt)
    rhs[3:] = -f0
    q = np.linalg.solve(K, rhs)
    x[0:7] = q
    x[14:18] = B @ q
    x[22:26] = current_a
    return x
