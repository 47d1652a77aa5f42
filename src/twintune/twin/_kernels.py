"""Compiled kernels of the twin (model page §2–5). Flat float64 arrays in, numbers out.

Layout of the parameter vector ``p`` (packed by ``Twin``; indices below are compile-time
constants). Gains ``g`` are K of eq. (7): [Kp_pos, Kp_vel, Ki_vel, PP2, PP3, f_H].

Timing of one position sample k (t_k = k T_s1):
  1. the scale is read (noise, quantization), e_x = x_ref - x_meas, the metrics accumulate;
  2. the direction detector, the reversal peak and the velocity command are updated;
  3. ``rate`` = T_s1/T_s2 velocity samples follow, each: encoder read, speed by backward
     difference, PI with anti-windup and friction feed-forward, current-command saturation;
     then ``n_sub`` physics sub-steps of h = T_s2/n_sub with the current command held.

Physics sub-step (semi-implicit Euler on the mechanics, the current lag integrated exactly):
the shaft torque is evaluated at the start of the sub-step, speeds are advanced, then the
angles with the new speeds. Friction follows Karnopp: inside |w_L| < v_stick the load sticks
while |T_s| <= F_C; a sliding load whose speed would change sign within one sub-step stops at
zero instead, so friction never reverses the motion (no chattering at zero crossing).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

# --- parameter vector layout --------------------------------------------------------------
P_INV_JM = 0  # 1/J_M
P_INV_JL = 1  # 1/J_L
P_KS = 2  # shaft stiffness
P_BS = 3  # shaft damping
P_HALF_GAP = 4  # b/2 at the motor shaft (rad)
P_FC = 5  # Coulomb friction (N m)
P_FV = 6  # viscous friction (N m s/rad)
P_VSTICK = 7  # Karnopp band (rad/s)
P_KT = 8  # torque constant
P_DECAY_I = 9  # exp(-h/tau_i), 0 for an ideal current loop
P_MEAN_I = 10  # mean of the lag's transient over a sub-step: tau/h (1 - exp(-h/tau))
P_IMAX = 11
P_RT = 12  # table travel per motor radian
P_QX = 13  # scale quantization (0 = none)
P_SIGX = 14  # scale noise std
P_QTH = 15  # encoder quantization (rad, 0 = none)
P_FB_MOTOR = 16  # 1.0: position feedback from the motor encoder, 0.0: from the linear scale
P_KFF = 17
P_WMAX = 18
P_EMAX = 19
P_IFF = 20  # friction feed-forward current F_C,nom / K_t (0 = off)
P_TS1 = 21
P_TS2 = 22
P_H = 23  # physics step
P_RATE = 24  # T_s1 / T_s2
P_NSUB = 25
P_INV_QX = 26  # 1/q_x (0 = none)
P_INV_QTH = 27  # 1/q_theta (0 = none)
P_SIZE = 28

# --- metrics vector layout ----------------------------------------------------------------
M_MAXE = 0
M_ITAE = 1
M_IAE = 2
M_ISE = 3
M_IAU = 4
M_ABORTED = 5
M_N_DONE = 6  # position samples completed
M_MAX_I = 7  # max |i_cmd|
M_SAT = 8  # fraction of velocity samples with |i_cmd| at I_max
M_SIZE = 9

# --- trace layout (rows of the trace matrix, one column per position sample) --------------
T_X = 0  # true table position (m)
T_E = 1  # measured following error e_x (m)
T_WM = 2  # motor speed (rad/s)
T_WL = 3  # load speed (rad/s)
T_WCMD = 4  # velocity command (rad/s)
T_ICMD = 5  # current command of the first velocity sample of the period (A)
T_I = 6  # actual current at the sample instant (A)
T_XM = 7  # table position from the motor encoder, r_t * quantized theta_M (m)
T_SIZE = 8

_jit = nb.njit(cache=True, fastmath=False, error_model="numpy")


@nb.njit(cache=True, inline="always", error_model="numpy")
def _shaft_torque(thM, wM, thL, wL, ks, bs, half_gap):
    """Shaft torque with backlash; the contact never pulls (Modelica's ElastoBacklash)."""
    delta = thM - thL
    if half_gap <= 0.0:
        return ks * delta + bs * (wM - wL)
    if delta > half_gap:
        t = ks * (delta - half_gap) + bs * (wM - wL)
        return t if t > 0.0 else 0.0
    if delta < -half_gap:
        t = ks * (delta + half_gap) + bs * (wM - wL)
        return t if t < 0.0 else 0.0
    return 0.0


@nb.njit(cache=True, inline="always", error_model="numpy")
def _mech_step(thM, wM, thL, wL, torque, h, inv_jm, inv_jl, ks, bs, half_gap, fc, fv, vstick):
    """One semi-implicit Euler step of the two-mass mechanics with Karnopp friction."""
    ts = _shaft_torque(thM, wM, thL, wL, ks, bs, half_gap)
    wM_new = wM + h * (torque - ts) * inv_jm
    if fc > 0.0 and -vstick < wL < vstick:
        # Karnopp: stick while the driving torque is within the static friction.
        if -fc <= ts <= fc:
            wL_new = 0.0
        else:
            tf = fc if ts > 0.0 else -fc
            wL_new = wL + h * (ts - tf) * inv_jl
    else:
        tf = fv * wL
        if wL > 0.0:
            tf += fc
        elif wL < 0.0:
            tf -= fc
        wL_new = wL + h * (ts - tf) * inv_jl
        if fc > 0.0 and wL_new * wL < 0.0:
            wL_new = 0.0  # friction stops the load; it cannot drive it backwards
    return thM + h * wM_new, wM_new, thL + h * wL_new, wL_new


@nb.njit(cache=True, inline="always", error_model="numpy")
def _physics(p, thM, wM, thL, wL, i_act, i_cmd, n_sub):
    """Advance the current lag and the mechanics over ``n_sub`` sub-steps, i_cmd held."""
    h = p[P_H]
    decay = p[P_DECAY_I]
    mean = p[P_MEAN_I]
    kt = p[P_KT]
    inv_jm = p[P_INV_JM]
    inv_jl = p[P_INV_JL]
    ks = p[P_KS]
    bs = p[P_BS]
    half_gap = p[P_HALF_GAP]
    fc = p[P_FC]
    fv = p[P_FV]
    vstick = p[P_VSTICK]
    for _ in range(n_sub):
        # exact mean current over the sub-step, then exact end value (first-order lag)
        dev = i_act - i_cmd
        torque = kt * (i_cmd + dev * mean)
        i_act = i_cmd + dev * decay
        thM, wM, thL, wL = _mech_step(
            thM, wM, thL, wL, torque, h, inv_jm, inv_jl, ks, bs, half_gap, fc, fv, vstick
        )
    return thM, wM, thL, wL, i_act


@nb.njit(cache=True, inline="always", error_model="numpy")
def _quantize(x, q, inv_q):
    # multiply by the inverse step: a division would sit on the loop's critical path
    if q > 0.0:
        return math.floor(x * inv_q + 0.5) * q
    return x


@_jit
def cascade(p, g, x_ref, v_ref, noise, metrics, record, traces):
    """The whole axis: CNC position loop over the drive's velocity loop over the plant.

    ``metrics`` (length M_SIZE) is filled in place; with ``record`` the trace matrix
    (T_SIZE x n) is filled at the position-loop rate.
    """
    kp_pos = g[0]
    kp_vel = g[1]
    ki_vel = g[2]
    pp2 = g[3]
    pp3 = g[4]
    f_h = g[5]

    rt = p[P_RT]
    inv_rt = 1.0 / rt
    qx = p[P_QX]
    inv_qx = p[P_INV_QX]
    sigx = p[P_SIGX]
    qth = p[P_QTH]
    inv_qth = p[P_INV_QTH]
    fb_motor = p[P_FB_MOTOR] > 0.5
    kff = p[P_KFF]
    wmax = p[P_WMAX]
    emax = p[P_EMAX]
    iff = p[P_IFF]
    imax = p[P_IMAX]
    ts1 = p[P_TS1]
    ts2 = p[P_TS2]
    rate = int(p[P_RATE])
    n_sub = int(p[P_NSUB])
    inv_ts2 = 1.0 / ts2

    amp = pp2 if pp3 > 0.0 else 0.0
    decay_rp = math.exp(-ts1 / pp3) if pp3 > 0.0 else 0.0

    n = x_ref.shape[0]
    thL = x_ref[0] * inv_rt
    thM = thL
    wM = 0.0
    wL = 0.0
    i_act = 0.0
    integ = 0.0
    direction = 0.0
    rp = 0.0
    th_prev = _quantize(thM, qth, inv_qth)

    max_e = 0.0
    itae = 0.0
    iae = 0.0
    ise = 0.0
    iau = 0.0
    max_i = 0.0
    n_sat = 0
    aborted = 0.0
    n_done = 0

    for k in range(n):
        x_true = rt * (thM if fb_motor else thL)
        x_meas = _quantize(x_true + sigx * noise[k], qx, inv_qx)
        e = x_ref[k] - x_meas
        ae = abs(e)
        # NaN fails every comparison: `not ae <= emax` also catches a non-finite state.
        if not (ae <= emax) or not (abs(wM) < 1e9):
            aborted = 1.0
            break
        if ae > max_e:
            max_e = ae
        itae += (k * ts1) * ae
        iae += ae
        ise += e * e

        # direction detector with hysteresis on the reference motor speed
        w_ref = v_ref[k] * inv_rt
        if w_ref > f_h and direction != 1.0:
            direction = 1.0
            rp = amp
        elif w_ref < -f_h and direction != -1.0:
            direction = -1.0
            rp = amp
        else:
            rp *= decay_rp
            if rp < 1e-30:
                rp = 0.0  # keep the decayed peak out of denormal arithmetic
        w_cmd = (kp_pos * e + kff * v_ref[k]) * inv_rt + direction * rp
        if w_cmd > wmax:
            w_cmd = wmax
        elif w_cmd < -wmax:
            w_cmd = -wmax

        if record:
            traces[T_X, k] = rt * thL
            traces[T_E, k] = e
            traces[T_WM, k] = wM
            traces[T_WL, k] = wL
            traces[T_WCMD, k] = w_cmd
            traces[T_I, k] = i_act
            traces[T_XM, k] = rt * _quantize(thM, qth, inv_qth)

        for j in range(rate):
            th_meas = _quantize(thM, qth, inv_qth)
            w_meas = (th_meas - th_prev) * inv_ts2
            th_prev = th_meas
            ew = w_cmd - w_meas
            integ += ki_vel * ew
            if integ > imax:
                integ = imax
            elif integ < -imax:
                integ = -imax
            i_cmd = kp_vel * ew + integ + direction * iff
            if i_cmd >= imax:
                i_cmd = imax
                n_sat += 1
            elif i_cmd <= -imax:
                i_cmd = -imax
                n_sat += 1
            ai = abs(i_cmd)
            iau += ai
            if ai > max_i:
                max_i = ai
            if record and j == 0:
                traces[T_ICMD, k] = i_cmd
            thM, wM, thL, wL, i_act = _physics(p, thM, wM, thL, wL, i_act, i_cmd, n_sub)
        n_done += 1

    metrics[M_MAXE] = max_e
    metrics[M_ITAE] = itae * ts1
    metrics[M_IAE] = iae * ts1
    metrics[M_ISE] = ise * ts1
    metrics[M_IAU] = iau * ts2
    metrics[M_ABORTED] = aborted
    metrics[M_N_DONE] = n_done
    metrics[M_MAX_I] = max_i
    metrics[M_SAT] = n_sat / max(1, n_done * rate)


@nb.njit(cache=True, parallel=True, fastmath=False, error_model="numpy")
def cascade_batch(p, G, x_ref, v_ref, noise, out):
    """Metrics of many gain vectors (rows of G) on one reference, candidates in parallel."""
    dummy = np.empty((T_SIZE, 0))
    for c in nb.prange(G.shape[0]):
        cascade(p, G[c], x_ref, v_ref, noise, out[c], False, dummy)


@_jit
def cascade_serial(p, G, x_ref, v_ref, noise, out):
    """The same as ``cascade_batch`` on one thread (for benchmarks and small batches)."""
    dummy = np.empty((T_SIZE, 0))
    for c in range(G.shape[0]):
        cascade(p, G[c], x_ref, v_ref, noise, out[c], False, dummy)


@_jit
def plant(p, torque, steps_per_sample, state, out):
    """The open plant: motor torque in (held over each sample), speeds and angles out.

    ``state`` = [theta_M, omega_M, theta_L, omega_L] is updated in place; ``out`` (n x 4)
    receives the state at the end of each sample. The current loop is bypassed.
    """
    thM, wM, thL, wL = state[0], state[1], state[2], state[3]
    h = p[P_H]
    for k in range(torque.shape[0]):
        for _ in range(steps_per_sample):
            thM, wM, thL, wL = _mech_step(
                thM,
                wM,
                thL,
                wL,
                torque[k],
                h,
                p[P_INV_JM],
                p[P_INV_JL],
                p[P_KS],
                p[P_BS],
                p[P_HALF_GAP],
                p[P_FC],
                p[P_FV],
                p[P_VSTICK],
            )
        out[k, 0] = thM
        out[k, 1] = wM
        out[k, 2] = thL
        out[k, 3] = wL
    state[0], state[1], state[2], state[3] = thM, wM, thL, wL


@_jit
def velocity_loop(p, kp_vel, ki_vel, f_h, w_cmd, i_inject, out):
    """The drive's closed velocity loop alone, one row of ``out`` per velocity sample.

    Inputs at the velocity-loop rate: the speed command and a current added to the PI's
    output before saturation (the injection point of a drive's frequency-response test).
    The friction feed-forward direction follows the command with hysteresis ``f_h``.
    Rows of ``out``: [w_meas, w_M, w_L, i_cmd, i_act, theta_M, theta_L].
    Returns the number of samples completed (fewer if the state became non-finite).
    """
    qth = p[P_QTH]
    inv_qth = p[P_INV_QTH]
    imax = p[P_IMAX]
    iff = p[P_IFF]
    inv_ts2 = 1.0 / p[P_TS2]
    n_sub = int(p[P_NSUB])
    thM = 0.0
    wM = 0.0
    thL = 0.0
    wL = 0.0
    i_act = 0.0
    integ = 0.0
    direction = 0.0
    th_prev = _quantize(thM, qth, inv_qth)
    for k in range(w_cmd.shape[0]):
        if not (abs(wM) < 1e9):
            return k
        th_meas = _quantize(thM, qth, inv_qth)
        w_meas = (th_meas - th_prev) * inv_ts2
        th_prev = th_meas
        if w_cmd[k] > f_h:
            direction = 1.0
        elif w_cmd[k] < -f_h:
            direction = -1.0
        ew = w_cmd[k] - w_meas
        integ += ki_vel * ew
        if integ > imax:
            integ = imax
        elif integ < -imax:
            integ = -imax
        i_cmd = kp_vel * ew + integ + direction * iff + i_inject[k]
        if i_cmd > imax:
            i_cmd = imax
        elif i_cmd < -imax:
            i_cmd = -imax
        out[k, 0] = w_meas
        out[k, 1] = wM
        out[k, 2] = wL
        out[k, 3] = i_cmd
        out[k, 4] = i_act
        out[k, 5] = thM
        out[k, 6] = thL
        thM, wM, thL, wL, i_act = _physics(p, thM, wM, thL, wL, i_act, i_cmd, n_sub)
    return w_cmd.shape[0]
