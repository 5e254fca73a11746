"""Compiled inner loop of the two-link arm: fixed-step physics, sampled control.

The rig's linear dynamics (structure, engaged gear mesh, velocity loops, armature, sensor
filters) are advanced *exactly* over each physics step by their zero-order-hold
discretisation, x ← Φ x + Γ w; only the nonlinear remainder is explicit, fed in as held
inputs: the torque and voltage saturations, the backlash (its force minus the engaged
mesh's) and the friction beyond its viscous part. Without nonlinearity the simulation thus
reproduces the linear model to round-off, whatever the step.

Friction with true sticking: joints already sliding get their sliding friction; joints at
rest, or whose sliding would reverse within the step, get the friction that makes their
velocity end at exactly zero — a small linear system through the columns of Γ — as long as
it stays within the break-away level, else they slide (Karnopp's rule for a coupled system).

At every control tick the sensor filter outputs and the quantised encoders are sampled, the
held joint's PID computes its command from its encoder, and both commands are held until
the next tick (zero-order-hold D/A). A/D quantisation, clipping and noise come afterwards.
"""

from __future__ import annotations

import numpy as np

from jointscope.sim._jit import njit
from jointscope.sim.elements import backlash_force, friction_step

# Indices into the float parameter vector ``par`` of :func:`run`.
P_SH_KV, P_SH_KCMD, P_SH_TLIM = 0, 1, 2
P_EL_KAMP, P_EL_KCMD, P_EL_KTACH, P_EL_VLIM = 3, 4, 5, 6
P_GEAR_N, P_GEAR_GAP, P_GEAR_K, P_GEAR_C = 7, 8, 9, 10
P_KP, P_KI, P_KD = 11, 12, 13
P_ENC_STEP = 14
N_PAR = 15


@njit(cache=True)
def run(
    n_ticks, n_sub, T, n, Phi, G, C_sensors, fric_dofs, fric, par, excited, u_exc,
    i_theta1, i_thetam, i_theta2, out_sensors, out_enc, out_effort,
):
    """Simulate ``n_ticks`` control periods; fill the output arrays.

    Phi (n_x, n_x), G (n_x, 3 + n): the ZOH discretisation of the linear part at the
    physics step, inputs [u_shoulder, u_elbow, Δe_a, forces (n)]. C_sensors (m, n_x): rows of
    the state sampled at every tick (the four sensors first, then any others).
    out_sensors (n_ticks, m): those samples (the low-passed sensor voltages before the A/D);
    out_enc (n_ticks, 2): quantised shoulder and elbow (θm/N) encoder angles [rad];
    out_effort (n_ticks,): the held joint's PID command [V].
    """
    n_x = Phi.shape[0]
    x = np.zeros(n_x)
    x_free = np.zeros(n_x)
    x_new = np.zeros(n_x)
    f_nl = np.zeros(n)
    n_f = fric_dofs.size
    Gf = np.empty((n_x, n_f))
    for j in range(n_f):
        for i in range(n_x):
            Gf[i, j] = G[i, 3 + fric_dofs[j]]
    phi = np.zeros(n_f)
    stick = np.zeros(n_f, np.bool_)
    v_prev = np.zeros(n)
    integ = 0.0
    e_prev = 0.0
    ratio = par[P_GEAR_N]
    enc_step = par[P_ENC_STEP]
    for k in range(n_ticks):
        # Sample (the command of this tick has not acted yet).
        for s in range(C_sensors.shape[0]):
            acc = 0.0
            for i in range(n_x):
                acc += C_sensors[s, i] * x[i]
            out_sensors[k, s] = acc
        enc1 = x[i_theta1]
        enc2 = x[i_thetam] / ratio
        if enc_step > 0.0:
            enc1 = np.round(enc1 / enc_step) * enc_step
            enc2 = np.round(enc2 / enc_step) * enc_step
        out_enc[k, 0] = enc1
        out_enc[k, 1] = enc2
        # PID of the held joint (reference: the posture it started in).
        err = -(enc2 if excited == 0 else enc1)
        integ += err * T
        u_hold = par[P_KP] * err + par[P_KI] * integ + par[P_KD] * (err - e_prev) / T
        e_prev = err
        out_effort[k] = u_hold
        if excited == 0:
            u_sh, u_el = u_exc[k], u_hold
        else:
            u_sh, u_el = u_hold, u_exc[k]
        for _ in range(n_sub):
            for i in range(n):
                f_nl[i] = 0.0
                v_prev[i] = x[n + i]
            # Saturations: the linear part applies the unsaturated torque and voltage.
            tau = par[P_SH_KV] * (par[P_SH_KCMD] * u_sh - v_prev[i_theta1])
            f_nl[i_theta1] += min(max(tau, -par[P_SH_TLIM]), par[P_SH_TLIM]) - tau
            e_a = par[P_EL_KAMP] * (par[P_EL_KCMD] * u_el - par[P_EL_KTACH] * v_prev[i_thetam])
            d_e = min(max(e_a, -par[P_EL_VLIM]), par[P_EL_VLIM]) - e_a
            # Backlash: its force minus the engaged mesh's, which the linear part applies.
            delta = x[i_thetam] / ratio - x[i_theta2]
            rate = v_prev[i_thetam] / ratio - v_prev[i_theta2]
            t_b = backlash_force(delta, rate, par[P_GEAR_GAP], par[P_GEAR_K], par[P_GEAR_C])
            d_t = t_b - (par[P_GEAR_K] * delta + par[P_GEAR_C] * rate)
            f_nl[i_theta2] += d_t
            f_nl[i_thetam] -= d_t / ratio
            for i in range(n_x):
                acc = G[i, 0] * u_sh + G[i, 1] * u_el + G[i, 2] * d_e
                for j in range(n):
                    acc += G[i, 3 + j] * f_nl[j]
                for j in range(n_x):
                    acc += Phi[i, j] * x[j]
                x_free[i] = acc
            friction_step(x_free, Gf, n, fric_dofs, fric, x, v_prev, phi, stick, x_new)
            for i in range(n_x):
                x[i] = x_new[i]
