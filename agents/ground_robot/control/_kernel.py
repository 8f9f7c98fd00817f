"""Compiled (numba) PF-MPEPC prediction: the same algorithm as ``pfmpepc.predict_numpy``.

One loop over candidates (outer), steps, particles; per-candidate quantities (control law,
motion-model variances) are computed once per step, and the rotation of the alpha disturbance
once per cycle. The bearing of the candidate's target from each particle is tracked by the small
turn of the line of sight (an exact atan2 series, not a second ``atan2``). Only value-safe
fast-math flags (no NaN/inf, FMA contraction, reciprocals; no reassociation, no approximate
functions), so results agree with the numpy path and the plain reference to rounding.
Compiled lazily on first call (no on-disk cache: the core writes no files).
"""

from __future__ import annotations

import math

import numba
import numpy as np

TWO_PI = 2.0 * math.pi


@numba.njit(cache=False, inline="always")
def _wrap(a: float) -> float:
    # to [-pi, pi); the arguments here are within a few turns, so subtracting turns is cheaper than fmod
    while a >= math.pi:
        a -= TWO_PI
    while a < -math.pi:
        a += TWO_PI
    return a


@numba.njit(cache=False, inline="always")
def _sin_over_x(x: float) -> float:
    if x == 0.0:
        return 1.0
    return math.sin(x) / x


@numba.njit(cache=False, inline="always", error_model="numpy")
def _angle_between(cross: float, dot: float) -> float:
    """atan2(cross, dot): odd Taylor series of atan to z^15 when |z| <= 0.1 (exact to rounding)."""
    if dot > 0.0 and abs(cross) <= 0.1 * dot:
        z = cross / dot
        z2 = z * z
        return z * (1.0 + z2 * (-1.0 / 3.0 + z2 * (1.0 / 5.0 + z2 * (-1.0 / 7.0 + z2 * (
            1.0 / 9.0 + z2 * (-1.0 / 11.0 + z2 * (1.0 / 13.0 - z2 / 15.0)))))))
    return math.atan2(cross, dot)


@numba.njit(cache=False, error_model="numpy", fastmath={"nnan", "ninf", "nsz", "contract", "arcp"})
def _grid_cost(grid, ox, oy, inv_res, x, y):  # type: ignore[no-untyped-def]
    rows, cols = grid.shape
    if rows == 0:
        return 0.0
    fc = (x - ox) * inv_res
    fr = (y - oy) * inv_res
    if fc < 0.0 or fr < 0.0 or fc >= cols or fr >= rows:
        return 0.0
    return grid[int(fr), int(fc)]


@numba.njit(cache=False, error_model="numpy", fastmath={"nnan", "ninf", "nsz", "contract", "arcp"})
def predict_kernel(  # type: ignore[no-untyped-def]
    pose0, vel0, goal_xy, cand, motion, epn, ru,
    grid1, o1x, o1y, res1, grid2, o2x, o2y, res2,
    people, people_r, cm_r, cm_decay, cm_infl,
    gamma, kk, hh, vmax, vmin, wmax, amax, dwmax, dt,
    a1, a2, a3, a4, ep_std, inv2s2, n_thresh, coll_cost,
    terms, command, mean_xyth, coll, first_coll, parts,
):
    C = cand.shape[0]
    H = motion.shape[0]
    M = motion.shape[1]
    P = people.shape[1]
    S = people.shape[2]
    per_cand = people.shape[0] > 1
    keep = parts.shape[0] > 0
    x = np.empty(M)
    y = np.empty(M)
    th = np.empty(M)
    tpx = np.empty(M)
    tpy = np.empty(M)
    tpt = np.empty(M)
    er = np.empty(M)
    ea = np.empty(M)
    eb = np.empty(M)
    w = np.empty(M)
    bt = np.empty(M)
    cw = np.empty(M)
    nx = np.empty(M)
    ny = np.empty(M)
    nt = np.empty(M)
    idx = np.empty(M, dtype=np.int64)
    # the alpha disturbance is shared by all candidates: its rotation is computed once
    cna = np.empty((H, M))
    sna = np.empty((H, M))
    for i in range(H):
        for m in range(M):
            na = ep_std[1] * epn[i, m, 1]
            cna[i, m] = math.cos(na)
            sna[i, m] = math.sin(na)
    inv1 = 1.0 / res1
    inv2 = 1.0 / res2
    dv_lim = amax * dt
    dw_lim = dwmax * dt
    for c in range(C):
        bearing0 = pose0[2] + cand[c, 1]
        tx = pose0[0] + cand[c, 0] * math.cos(bearing0)
        ty = pose0[1] + cand[c, 0] * math.sin(bearing0)
        tt = _wrap(bearing0 + cand[c, 2])
        b0 = math.atan2(ty - pose0[1], tx - pose0[0]) if (tx != pose0[0] or ty != pose0[1]) else pose0[2]
        for m in range(M):
            bt[m] = b0
            x[m] = pose0[0]
            y[m] = pose0[1]
            th[m] = pose0[2]
            tpx[m] = tx
            tpy[m] = ty
            tpt[m] = tt
            er[m] = cand[c, 0]
            ea[m] = cand[c, 1]
            eb[m] = cand[c, 2]
            w[m] = 1.0 / M
        vp = vel0[0]
        wp = vel0[1]
        t0 = 0.0
        t1 = 0.0
        t2 = 0.0
        t3 = 0.0
        cmax = 0.0
        first = H + 1
        pc = c if per_cand else 0
        mean_xyth[c, 0, 0] = pose0[0]
        mean_xyth[c, 0, 1] = pose0[1]
        mean_xyth[c, 0, 2] = pose0[2]
        if keep:
            for m in range(M):
                parts[c, 0, m, 0] = x[m]
                parts[c, 0, m, 1] = y[m]
                parts[c, 0, m, 2] = th[m]
        for i in range(H):
            # weighted mean of the equilibrium-point particles (about particle 0)
            mr = 0.0
            ma = 0.0
            mb = 0.0
            for m in range(M):
                mr += w[m] * (er[m] - er[0])
                ma += w[m] * _wrap(ea[m] - ea[0])
                mb += w[m] * _wrap(eb[m] - eb[0])
            rho = er[0] + mr
            al = _wrap(ea[0] + ma)
            be = _wrap(eb[0] + mb)
            ca = math.cos(al)
            v = gamma * rho * ca  # (8.8)
            om = kk * al + gamma * ca * _sin_over_x(al) * (al - hh * be)  # (8.9)
            # (8.29): common scale factor
            s_v = 1.0
            if v > vmax:
                s_v = vmax / v
            if vmin < 0.0 and v < vmin:
                s_v = vmin / v
            s_w = 1.0
            if abs(om) > wmax:
                s_w = wmax / abs(om)
            s = min(s_v, s_w)
            v = v * s
            om = om * s
            if vmin >= 0.0:
                v = min(max(v, vmin), vmax)
            # (8.30)
            v = min(max(v, vp - dv_lim), vp + dv_lim)
            om = min(max(om, wp - dw_lim), wp + dw_lim)
            if i == 0:
                command[c, 0] = v
                command[c, 1] = om
            t1 += om * om
            t2 += ((v - vp) / dt) ** 2 + ((om - wp) / dt) ** 2
            vp = v
            wp = om
            # motion model constants of this step (8.23)
            rot = 0.5 * om * dt
            trans = v * dt * _sin_over_x(rot)
            sd_rot = math.sqrt(a1 * rot * rot + a2 * trans * trans)
            sd_tr = math.sqrt(a3 * trans * trans + a4 * 2.0 * rot * rot)
            tot = 0.0
            pos = 0.0
            obs = 0.0
            ncoll = 0
            sx = 0.0
            sy = 0.0
            ss = 0.0
            for m in range(M):
                r1 = rot + sd_rot * motion[i, m, 0]
                tr = trans + sd_tr * motion[i, m, 1]
                r2 = rot + sd_rot * motion[i, m, 2]
                hd = th[m] + r1
                xo = x[m]
                yo = y[m]
                xm = xo + tr * math.cos(hd)
                ym = yo + tr * math.sin(hd)
                tm = _wrap(th[m] + r1 + r2)
                x[m] = xm
                y[m] = ym
                th[m] = tm
                # set-point bearing: the candidate's target seen from the new state, tracked by
                # the (small) turn of the line of sight since the previous state
                dx = tx - xm
                dy = ty - ym
                r_t = math.sqrt(dx * dx + dy * dy)
                ox = tx - xo
                oy = ty - yo
                if r_t > 0.0 and (ox != 0.0 or oy != 0.0):
                    b_t = _wrap(bt[m] + _angle_between(ox * dy - oy * dx, ox * dx + oy * dy))
                elif r_t > 0.0:
                    b_t = math.atan2(dy, dx)
                else:
                    b_t = tm  # on the target: bearing = heading
                bt[m] = b_t
                # (8.24): EP particle observed from the new state, with disturbance
                ux = tpx[m] - xm
                uy = tpy[m] - ym
                rp = math.sqrt(ux * ux + uy * uy)
                if rp > 0.0 and r_t > 0.0:
                    dlt = _angle_between(dx * uy - dy * ux, dx * ux + dy * uy)
                    bp = _wrap(b_t + dlt)
                else:
                    bp = math.atan2(uy, ux) if rp > 0.0 else tm
                    dlt = _wrap(bp - b_t)
                o_r = rp + ep_std[0] * epn[i, m, 0]
                o_a = _wrap(_wrap(bp - tm) + ep_std[1] * epn[i, m, 1])
                o_b = _wrap(_wrap(tpt[m] - bp) + ep_std[2] * epn[i, m, 2])
                # (8.25)-(8.26): likelihood of the observed EP against the set-point
                d_r = o_r - r_t
                d_a = _wrap(dlt + ep_std[1] * epn[i, m, 1])
                d_b = _wrap(tpt[m] - tt - dlt + ep_std[2] * epn[i, m, 2])
                wm = w[m] * math.exp(-(d_r * d_r + d_a * d_a + d_b * d_b) * inv2s2)
                w[m] = wm
                tot += wm
                er[m] = o_r
                ea[m] = o_a
                eb[m] = o_b
                # back to the map frame: bearing tm + o_a = bp + n_alpha (mod 2 pi), rotate (ux, uy)
                if rp > 0.0:
                    cb = ux / rp
                    sb = uy / rp
                else:
                    cb = math.cos(bp)
                    sb = math.sin(bp)
                tpx[m] = xm + o_r * (cb * cna[i, m] - sb * sna[i, m])
                tpy[m] = ym + o_r * (sb * cna[i, m] + cb * sna[i, m])
                tpt[m] = _wrap(tm + o_a + o_b)
                # cost terms at x(k+i+1|k)
                gx = xm - goal_xy[0]
                gy = ym - goal_xy[1]
                pos += gx * gx + gy * gy
                co = max(_grid_cost(grid1, o1x, o1y, inv1, xm, ym), _grid_cost(grid2, o2x, o2y, inv2, xm, ym))
                if P > 0:
                    sidx = min(i + 1, S - 1)
                    dmin = 1e300
                    for p in range(P):
                        qx = xm - people[pc, p, sidx, 0]
                        qy = ym - people[pc, p, sidx, 1]
                        dp = math.sqrt(qx * qx + qy * qy)
                        if dp < dmin:
                            dmin = dp
                    dmin = max(dmin - people_r, 0.0)
                    if dmin <= 0.0:
                        cp = 253.0
                    elif dmin > cm_infl:
                        cp = 0.0
                    elif dmin <= cm_r:
                        cp = 253.0
                    else:
                        cp = 252.0 * math.exp(-cm_decay * (dmin - cm_r))
                    co = max(co, cp)
                obs += co * co
                if co >= coll_cost:
                    ncoll += 1
                sx += xm
                sy += ym
                ss += _wrap(tm - th[0])
            # normalise, n_eff (8.27), systematic resampling (SIR)
            if not tot > 0.0:
                for m in range(M):
                    w[m] = 1.0 / M
            else:
                for m in range(M):
                    w[m] = w[m] / tot
            s2 = 0.0
            for m in range(M):
                s2 += w[m] * w[m]
            n_eff = 1.0 / s2
            if n_eff < n_thresh:
                acc = 0.0
                for m in range(M):
                    acc += w[m]
                    cw[m] = acc
                cw[M - 1] = 1.0
                k = 0
                for j in range(M):
                    pj = (ru[i] + j) / M
                    while k < M - 1 and cw[k] <= pj:
                        k += 1
                    idx[j] = k
                for j in range(M):
                    nx[j] = tpx[idx[j]]
                    ny[j] = tpy[idx[j]]
                    nt[j] = tpt[idx[j]]
                for j in range(M):
                    tpx[j] = nx[j]
                    tpy[j] = ny[j]
                    tpt[j] = nt[j]
                for j in range(M):
                    nx[j] = er[idx[j]]
                    ny[j] = ea[idx[j]]
                    nt[j] = eb[idx[j]]
                for j in range(M):
                    er[j] = nx[j]
                    ea[j] = ny[j]
                    eb[j] = nt[j]
                    w[j] = 1.0 / M
            t0 += pos / M
            t3 += obs / M
            if ncoll / M > cmax:
                cmax = ncoll / M
            if first == H + 1 and ncoll / M >= 0.5:
                first = i + 1
            mean_xyth[c, i + 1, 0] = sx / M
            mean_xyth[c, i + 1, 1] = sy / M
            mean_xyth[c, i + 1, 2] = _wrap(th[0] + ss / M)
            if keep:
                for m in range(M):
                    parts[c, i + 1, m, 0] = x[m]
                    parts[c, i + 1, m, 1] = y[m]
                    parts[c, i + 1, m, 2] = th[m]
        terms[c, 0] = t0
        terms[c, 1] = t1
        terms[c, 2] = t2
        terms[c, 3] = t3
        coll[c] = cmax
        first_coll[c] = first


@numba.njit(cache=False, error_model="numpy")
def _blocked_at(grid1, o1x, o1y, res1, grid2, o2x, o2y, res2, x, y, inscribed):  # type: ignore[no-untyped-def]
    c = max(_grid_cost(grid1, o1x, o1y, 1.0 / res1, x, y), _grid_cost(grid2, o2x, o2y, 1.0 / res2, x, y))
    return c >= inscribed


@numba.njit(cache=False, error_model="numpy")
def react_kernel(  # type: ignore[no-untyped-def]
    ppl, rob, dt, A, B, dt_pred, tau, c_push, c_side, c_behind, cos_fov, tie, commit, max_side, max_back,
    min_speed, r_sum, grid1, o1x, o1y, res1, grid2, o2x, o2y, res2, inscribed, out,
):
    """The loop of ``interaction.react_people`` (people reacting to each candidate's robot path)."""
    C = rob.shape[0]
    SR = rob.shape[1]
    P = ppl.shape[0]
    S = ppl.shape[1]
    for c in range(C):
        for p in range(P):
            for k in range(S):
                out[c, p, k, 0] = ppl[p, k, 0]
                out[c, p, k, 1] = ppl[p, k, 1]
            u0x = (ppl[p, 1, 0] - ppl[p, 0, 0]) / dt
            u0y = (ppl[p, 1, 1] - ppl[p, 0, 1]) / dt
            sp = math.sqrt(u0x * u0x + u0y * u0y)
            if sp < min_speed:
                continue
            ex = u0x / sp
            ey = u0y / sp
            rx_ = ey  # the person's right
            ry_ = -ex
            qx = ppl[p, 0, 0]
            qy = ppl[p, 0, 1]
            ux = u0x
            uy = u0y
            fixed = 0.0
            for k in range(S - 1):
                kr = min(k, SR - 1)
                k1 = min(kr + 1, SR - 1)
                k0 = max(kr - 1, 0)
                span = dt * max(1, k1 - k0)
                vrx = (rob[c, k1, 0] - rob[c, k0, 0]) / span
                vry = (rob[c, k1, 1] - rob[c, k0, 1]) / span
                relx = qx - rob[c, kr, 0]
                rely = qy - rob[c, kr, 1]
                d = math.sqrt(relx * relx + rely * rely)
                dd = max(d, 1e-9)
                nx = relx / dd
                ny = rely / dd
                sl = math.sqrt(vrx * vrx + vry * vry) * dt_pred
                evx = 0.0
                evy = 0.0
                if sl > 1e-12:
                    evx = vrx * dt_pred / sl
                    evy = vry * dt_pred / sl
                r2x = relx - sl * evx
                r2y = rely - sl * evy
                d2 = max(math.sqrt(r2x * r2x + r2y * r2y), 1e-9)
                b = max(0.5 * math.sqrt(max((dd + d2) ** 2 - sl * sl, 1e-18)), 1e-9)
                g = (dd + d2) / (4.0 * b)
                gx = g * (relx / dd + r2x / d2)
                gy = g * (rely / dd + r2y / d2)
                s = A * math.exp(-max(b - r_sum, 0.0) / B)
                if not (-(nx * ex + ny * ey) >= cos_fov):
                    s = c_behind * s
                lat = relx * rx_ + rely * ry_
                side = 1.0 if abs(lat) <= tie else (1.0 if lat > 0.0 else -1.0)
                if fixed != 0.0:
                    side = fixed
                elif s > commit:
                    fixed = side
                ax = (u0x - ux) / tau + s * (c_push * gx + c_side * side * rx_)
                ay = (u0y - uy) / tau + s * (c_push * gy + c_side * side * ry_)
                nux = ux + dt * ax
                nuy = uy + dt * ay
                v_lat = nux * rx_ + nuy * ry_
                v_lon = max(nux * ex + nuy * ey, -max_back)
                v_lat = min(max(v_lat, -max_side), max_side)
                nux = v_lon * ex + v_lat * rx_
                nuy = v_lon * ey + v_lat * ry_
                nqx = qx + dt * nux
                nqy = qy + dt * nuy
                if (_blocked_at(grid1, o1x, o1y, res1, grid2, o2x, o2y, res2, nqx, nqy, inscribed)
                        and not _blocked_at(grid1, o1x, o1y, res1, grid2, o2x, o2y, res2, qx, qy, inscribed)):
                    nux = v_lon * ex
                    nuy = v_lon * ey
                    nqx = qx + dt * nux
                    nqy = qy + dt * nuy
                qx = nqx
                qy = nqy
                ux = nux
                uy = nuy
                out[c, p, k + 1, 0] = qx
                out[c, p, k + 1, 1] = qy


@numba.njit(cache=False, error_model="numpy")
def nominal_kernel(pose0, vel0, cand, gamma, kk, hh, vmax, vmin, wmax, amax, dwmax, dt, out):  # type: ignore[no-untyped-def]
    """The loop of ``interaction.nominal_robot_xy``: each candidate's noise-free closed loop."""
    C = cand.shape[0]
    H = out.shape[1] - 1
    for c in range(C):
        b0 = pose0[2] + cand[c, 1]
        tx = pose0[0] + cand[c, 0] * math.cos(b0)
        ty = pose0[1] + cand[c, 0] * math.sin(b0)
        tt = b0 + cand[c, 2]
        x = pose0[0]
        y = pose0[1]
        th = pose0[2]
        vp = vel0[0]
        wp = vel0[1]
        out[c, 0, 0] = x
        out[c, 0, 1] = y
        for i in range(H):
            dx = tx - x
            dy = ty - y
            rho = math.sqrt(dx * dx + dy * dy)
            bear = math.atan2(dy, dx) if rho > 0.0 else th
            al = _wrap(bear - th)
            be = _wrap(tt - bear)
            ca = math.cos(al)
            v = gamma * rho * ca
            om = kk * al + gamma * ca * _sin_over_x(al) * (al - hh * be)
            s_v = 1.0
            if v > vmax:
                s_v = vmax / v
            if vmin < 0.0 and v < vmin:
                s_v = vmin / v
            s_w = 1.0
            if abs(om) > wmax:
                s_w = wmax / abs(om)
            s = min(s_v, s_w)
            v = v * s
            om = om * s
            if vmin >= 0.0:
                v = min(max(v, vmin), vmax)
            v = min(max(v, vp - amax * dt), vp + amax * dt)
            om = min(max(om, wp - dwmax * dt), wp + dwmax * dt)
            rot = 0.5 * om * dt
            trans = v * dt * _sin_over_x(rot)
            x += trans * math.cos(th + rot)
            y += trans * math.sin(th + rot)
            th += 2.0 * rot
            out[c, i + 1, 0] = x
            out[c, i + 1, 1] = y
            vp = v
            wp = om
