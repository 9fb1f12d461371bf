"""Compiled (numba) forms of the tracer's hottest steps, operation for operation the array code of tracer.py.

The array code stays the reference: every expression here is written in the same order of floating-point
operations as its numpy counterpart (no fastmath, no contraction into fused multiply-adds), so both engines give
bit-identical trajectories (tests/rockfall/test_engines.py). Random draws stay in numpy, in the same order.
`AVAILABLE` is false where numba is not installed; the tracer then uses the array code.
"""
from __future__ import annotations

import math

import numpy as np

try:
    from numba import njit
    AVAILABLE = True
except ImportError:      # numba is optional: the array code is the reference path
    AVAILABLE = False

    def njit(*args, **kwargs):
        return lambda f: f

# the codes of tracer.py (kept equal by a test)
FLYING, STOPPED = 0, 2
R_LEFT, R_MAXTIME, R_NODATA = 3, 5, 7
E_FLIGHT, E_STOP = 0, 4

_JIT = {"cache": True, "error_model": "numpy", "nogil": True}


@njit(**_JIT)
def _maximum(a, b):
    """np.maximum: NaN wins."""
    return a if (a >= b or a != a) else b


@njit(**_JIT)
def _minimum(a, b):
    """np.minimum: NaN wins."""
    return a if (a <= b or a != a) else b


@njit(**_JIT)
def _fmin(a, b):
    """np.fmin: NaN loses."""
    return a if (a <= b or b != b) else b


@njit(**_JIT)
def _fmax(a, b):
    """np.fmax: NaN loses."""
    return a if (a >= b or b != b) else b


@njit(**_JIT)
def entering_root(A, B, C):
    """tracer.entering_root for one block."""
    disc = B * B - 4.0 * A * C
    sq = math.sqrt(_maximum(disc, 0.0))
    q = -0.5 * (B + (sq if B >= 0 else -sq))
    r1, r2 = q / A, C / q
    lo, hi = _fmin(r1, r2), _fmax(r1, r2)
    root = hi if A < 0 else lo
    if disc < 0:
        root = 0.0 if A < 0 else np.inf
    return np.inf if root != root else root


@njit(**_JIT)
def _ballistic(p0x, p0y, p0z, v0x, v0y, v0z, g, ta):
    """Tracer._ballistic for one block: position and vertical velocity ta after (p0, v0)."""
    return p0x + v0x * ta, p0y + v0y * ta, p0z + v0z * ta - 0.5 * g * ta * ta, v0z - g * ta


@njit(**_JIT)
def _record(rec_f, rec_blk, rec_c, k, block, t, px, py, pz, vx, vy, vz, height, state, event):
    rec_blk[k] = block
    rec_f[k, 0], rec_f[k, 1], rec_f[k, 2], rec_f[k, 3] = t, px, py, pz
    rec_f[k, 4], rec_f[k, 5], rec_f[k, 6], rec_f[k, 7] = vx, vy, vz, height
    rec_c[k, 0], rec_c[k, 1] = state, event
    return k + 1


@njit(**_JIT)
def advance_flight(ids, p0, v0, tau, tf0, kx, ky, tnx, tny, stepx, stepy, pos, vel, t, state, reason,
                   coef, valid, npx, npy, x0, y0, h, s, g, kx_max, ky_max, max_time, xmax, ymax,
                   record, rec_f, rec_blk, rec_c, rec_n, imp_ids, imp_p, imp_v, imp_n):
    """Tracer._advance_flight for blocks `ids`, in place; writes the impacts into imp_* and returns their
    number and the new number of recorded points (rec_* must hold 2 more points per block)."""
    n_imp = 0
    for q in range(ids.shape[0]):
        i = ids[q]
        p0x, p0y, p0z = p0[i, 0], p0[i, 1], p0[i, 2]
        v0x, v0y, v0z = v0[i, 0], v0[i, 1], v0[i, 2]
        ta = tau[i]
        px, py = kx[i] // 2, ky[i] // 2
        patch = py * npx + px
        if not valid[patch]:         # this sub-cell's patch has a nodata corner: the block stops entering it
            ex, ey, ez, evz = _ballistic(p0x, p0y, p0z, v0x, v0y, v0z, g, ta)
            pos[i, 0], pos[i, 1], pos[i, 2] = ex, ey, ez
            vel[i, 0], vel[i, 1], vel[i, 2] = v0x, v0y, evz
            t[i] = tf0[i] + ta
            state[i], reason[i] = STOPPED, R_NODATA
            if record:
                rec_n = _record(rec_f, rec_blk, rec_c, rec_n, i, t[i], ex, ey, ez, v0x, v0y, evz, np.nan,
                                STOPPED, E_STOP)
            continue
        t_hi = _minimum(tnx[i], tny[i])
        seg = t_hi - ta
        a, b, c, d = coef[patch, 0], coef[patch, 1], coef[patch, 2], coef[patch, 3]
        x, y, z, vz = _ballistic(p0x, p0y, p0z, v0x, v0y, v0z, g, ta)
        u0 = (x - x0) / h - px
        w0 = (y - y0) / h - py
        du, dw = v0x / h, v0y / h
        A = -0.5 * g - d * du * dw
        Bq = vz - (b * du + c * dw + d * (u0 * dw + w0 * du))
        C = z - (a + b * u0 + c * w0 + d * u0 * w0)
        r = entering_root(A, Bq, C)
        below = C < -1e-7
        hit = below or ((seg > 1e-12) and (r >= -1e-12) and (r <= seg))
        r = 0.0 if below else _maximum(r, 0.0)
        end = r if hit else seg
        if end > 1e-12 and record:   # one sample at the highest point above ground, inside the sub-cell
            ts = _nan_to_num(-Bq / (2 * A) if A < 0 else 0.5 * end, 0.5)
            ts = _minimum(_maximum(ts, 0.05 * end), 0.95 * end)
            t_abs = ta + ts
            hgt = C + Bq * ts + A * (ts * ts)
            sx, sy, sz, svz = _ballistic(p0x, p0y, p0z, v0x, v0y, v0z, g, t_abs)
            rec_n = _record(rec_f, rec_blk, rec_c, rec_n, i, tf0[i] + t_abs, sx, sy, sz, v0x, v0y, svz, hgt,
                            FLYING, E_FLIGHT)
        if hit:                      # exact point on the patch surface, normal from the same patch
            t_imp = ta + r
            uu, ww = u0 + du * r, w0 + dw * r
            ix_, iy_, _, ivz = _ballistic(p0x, p0y, p0z, v0x, v0y, v0z, g, t_imp)
            imp_ids[n_imp] = i
            imp_p[n_imp, 0], imp_p[n_imp, 1], imp_p[n_imp, 2] = ix_, iy_, a + b * uu + c * ww + d * uu * ww
            imp_v[n_imp, 0], imp_v[n_imp, 1], imp_v[n_imp, 2] = v0x, v0y, ivz
            gx, gy = (b + d * ww) / h, (c + d * uu) / h
            nn = math.sqrt(gx * gx + gy * gy + 1.0)
            imp_n[n_imp, 0], imp_n[n_imp, 1], imp_n[n_imp, 2] = -gx / nn, -gy / nn, 1.0 / nn
            t[i] = tf0[i] + t_imp
            n_imp += 1
            continue
        tau[i] = t_hi                # no impact: step to the next sub-cell
        if tnx[i] <= tny[i]:
            kx[i] += stepx[i]
            tnx[i] = (x0 + s * (kx[i] + (1 if stepx[i] > 0 else 0)) - p0x) / v0x
        else:
            ky[i] += stepy[i]
            tny[i] = (y0 + s * (ky[i] + (1 if stepy[i] > 0 else 0)) - p0y) / v0y
        out = kx[i] < 0 or kx[i] >= kx_max or ky[i] < 0 or ky[i] >= ky_max
        if out or tf0[i] + tau[i] > max_time:
            ta = tau[i]
            ex, ey, ez, evz = _ballistic(p0x, p0y, p0z, v0x, v0y, v0z, g, ta)
            pos[i, 0], pos[i, 1], pos[i, 2] = ex, ey, ez
            vel[i, 0], vel[i, 1], vel[i, 2] = v0x, v0y, evz
            t[i] = tf0[i] + ta
            state[i], reason[i] = STOPPED, (R_LEFT if out else R_MAXTIME)
            if record:
                rec_n = _record(rec_f, rec_blk, rec_c, rec_n, i, t[i], ex, ey, ez, v0x, v0y, evz,
                                ez - _height(coef, npx, npy, x0, y0, h, _minimum(_maximum(ex, x0), xmax),
                                             _minimum(_maximum(ey, y0), ymax)), STOPPED, E_STOP)
    return n_imp, rec_n


@njit(**_JIT)
def _height(coef, npx, npy, x0, y0, h, x, y):
    """Terrain.height at one point."""
    fx = (x - x0) / h
    fy = (y - y0) / h
    px = min(max(np.int64(math.floor(fx)), 0), npx - 1)
    py = min(max(np.int64(math.floor(fy)), 0), npy - 1)
    u, w = fx - px, fy - py
    k = py * npx + px
    return coef[k, 0] + coef[k, 1] * u + coef[k, 2] * w + coef[k, 3] * u * w


@njit(**_JIT)
def empty_points(n):
    """Point storage for n points, (n, 8) floats, block ids and (n, 2) codes, allocated by numba's runtime
    (plain malloc): numpy advises huge pages for large arrays, and where the kernel then compacts memory on the
    first touch (transparent huge pages, defrag = madvise) that costs up to 1 CPU s per 300 MB, 0.1 s here."""
    return np.empty((n, 8)), np.empty(n, dtype=np.int64), np.empty((n, 2), dtype=np.int8)


@njit(**_JIT)
def count_points(rec_blk, n, start):
    """Points per block of one recorder chunk, added to start[block + 1]."""
    for k in range(n):
        start[rec_blk[k] + 1] += 1


@njit(**_JIT)
def scatter_points(rec_f, rec_blk, rec_c, n, start, f, blk, c):
    """Counting sort, one chunk at a time: each point goes to the next free row of its block (start), so the
    points come out grouped by block and chronological within each (what a stable argsort by block gives)."""
    for k in range(n):
        b = rec_blk[k]
        j = start[b]
        start[b] = j + 1
        blk[j] = b
        for r in range(rec_f.shape[1]):
            f[j, r] = rec_f[k, r]
        c[j, 0], c[j, 1] = rec_c[k, 0], rec_c[k, 1]


# ---------------------------------------------------------------------------------------------- rolling
ROLLING = 1
R_VELOCITY, R_PIT = 1, 2
E_ROLL = 2


@njit(**_JIT)
def _surface_ahead(coef, valid, npx, npy, x0, y0, h, x, y, dx, dy):
    """Tracer._surface_ahead at one point: height, unit normal, patch column/row, validity."""
    fx = (x - x0) / h
    fy = (y - y0) / h
    rx, ry = math.floor(fx + 0.5), math.floor(fy + 0.5)     # nearest integer (only used within 1e-9 of it)
    onx, ony = abs(fx - rx) < 1e-9, abs(fy - ry) < 1e-9
    px = np.int64((rx if dx >= 0 else rx - 1) if onx else math.floor(fx))
    py = np.int64((ry if dy >= 0 else ry - 1) if ony else math.floor(fy))
    px = min(max(px, 0), npx - 1)
    py = min(max(py, 0), npy - 1)
    u = (rx if onx else fx) - px
    w = (ry if ony else fy) - py
    k = py * npx + px
    a, b, c, d = coef[k, 0], coef[k, 1], coef[k, 2], coef[k, 3]
    z = a + b * u + c * w + d * u * w
    gx, gy = (b + d * w) / h, (c + d * u) / h
    nn = math.sqrt(gx * gx + gy * gy + 1.0)
    return z, -gx / nn, -gy / nn, 1.0 / nn, px, py, valid[k]


@njit(**_JIT)
def _nan_to_num(x, nan=0.0):
    """np.nan_to_num for one value."""
    if x != x:
        return nan
    if x == np.inf:
        return np.finfo(np.float64).max
    if x == -np.inf:
        return -np.finfo(np.float64).max
    return x


@njit(**_JIT)
def _first_crossing(A, V, c):
    """tracer.first_crossing for one value."""
    a2 = 0.5 * A
    disc = V * V + 4.0 * a2 * c
    sq = math.sqrt(_maximum(disc, 0.0))
    q = -0.5 * (V + (sq if V >= 0 else -sq))
    r1, r2 = q / a2, -c / q
    r1 = r1 if r1 > 0 else np.inf
    r2 = r2 if r2 > 0 else np.inf
    t = _fmin(r1, r2)
    return np.inf if (disc < 0 or t != t) else t


@njit(**_JIT)
def _start_flight_one(i, px_, py_, pz_, vx, vy, vz, state, pos, vel, p0, v0, t, tf0, tau, kx, ky, stepx, stepy,
                      tnx, tny, x0, y0, s, kx_max, ky_max):
    """Tracer._start_flight for one block."""
    state[i] = FLYING
    pos[i, 0], pos[i, 1], pos[i, 2] = px_, py_, pz_
    vel[i, 0], vel[i, 1], vel[i, 2] = vx, vy, vz
    p0[i, 0], p0[i, 1], p0[i, 2] = px_, py_, pz_
    v0[i, 0], v0[i, 1], v0[i, 2] = vx, vy, vz
    tf0[i] = t[i]
    tau[i] = 0.0
    for axis in range(2):
        org, kmax, p, v = (x0, kx_max, px_, vx) if axis == 0 else (y0, ky_max, py_, vy)
        f = (p - org) / s
        k = np.int64(math.floor(f) if v >= 0 else math.ceil(f) - 1)
        k = min(max(k, 0), kmax - 1)
        step = 1 if v > 0 else (-1 if v < 0 else 0)
        edge = org + s * (k + (1 if step > 0 else 0))
        tn = (edge - p) / v if step != 0 else np.inf
        if axis == 0:
            kx[i], stepx[i], tnx[i] = k, step, tn
        else:
            ky[i], stepy[i], tny[i] = k, step, tn


@njit(**_JIT)
def roll_ahead(ids, pos, vel, t, state, reason, coef, valid, npx, npy, x0, y0, h,
               record, rec_f, rec_blk, rec_c, rec_n, nrm, pxs, pys, ok):
    """First part of Tracer._roll: the patch each block rolls into (nrm, pxs, pys, ok); blocks heading into
    nodata stop. Returns the new number of recorded points."""
    for q in range(ids.shape[0]):
        i = ids[q]
        x, y, vx, vy, vz = pos[i, 0], pos[i, 1], vel[i, 0], vel[i, 1], vel[i, 2]
        speed = math.sqrt(vx * vx + vy * vy + vz * vz)
        _, n0, n1, n2, px, py, good = _surface_ahead(coef, valid, npx, npy, x0, y0, h, x, y, vx, vy)
        if speed == 0:               # at rest on an edge: the patch it will slide into
            _, n0, n1, n2, px, py, good = _surface_ahead(coef, valid, npx, npy, x0, y0, h, x, y,
                                                         _nan_to_num(n0), _nan_to_num(n1))
        nrm[q, 0], nrm[q, 1], nrm[q, 2], pxs[q], pys[q], ok[q] = n0, n1, n2, px, py, good
        if not good:                 # heading into a patch with a nodata corner: stop here
            state[i], reason[i] = STOPPED, R_NODATA
            if record:
                rec_n = _record(rec_f, rec_blk, rec_c, rec_n, i, t[i], x, y, pos[i, 2], vx, vy, vz, 0.0,
                                STOPPED, E_STOP)
    return rec_n


@njit(**_JIT)
def roll_step(ids, nrm, pxs, pys, ok, draws, friction_sd, friction, nx, ny, pos, vel, t, state, reason,
              reversals, p0, v0, tf0, tau, kx, ky, stepx, stepy, tnx, tny, coef, valid, npx, npy, x0, y0, h, s,
              g, kx_max, ky_max, xmax, ymax, stop_velocity, pit_reversals, transition_velocity, max_time,
              record, rec_f, rec_blk, rec_c, rec_n, imp_ids, imp_p, imp_v, imp_n):
    """The rest of Tracer._roll for the blocks with ok; `draws` are the standard normals of the friction
    scatter, one per such block in order. Returns the number of impacts (in imp_*) and of recorded points."""
    n_imp = 0
    j = -1
    for q in range(ids.shape[0]):
        if not ok[q]:
            continue
        j += 1
        i = ids[q]
        px_, py_, pz_ = pos[i, 0], pos[i, 1], pos[i, 2]
        vx, vy, vz = vel[i, 0], vel[i, 1], vel[i, 2]
        n0, n1, n2 = nrm[q, 0], nrm[q, 1], nrm[q, 2]
        speed = math.sqrt(vx * vx + vy * vy + vz * vz)
        ix = min(max(np.int64(math.floor((px_ - x0) / h + 0.5)), 0), nx - 1)
        iy = min(max(np.int64(math.floor((py_ - y0) / h + 0.5)), 0), ny - 1)
        mu = friction[iy, ix]
        if friction_sd > 0:
            mu = mu * (1.0 + friction_sd * draws[j])
        mu = _maximum(mu, 0.0)
        cosb = n2
        sinb = math.sqrt(_maximum(1.0 - cosb * cosb, 0.0))
        hold = mu * cosb >= sinb
        slow = speed < stop_velocity
        if slow and hold:
            state[i], reason[i] = STOPPED, R_VELOCITY
            if record:
                rec_n = _record(rec_f, rec_blk, rec_c, rec_n, i, t[i], px_, py_, pz_, vx, vy, vz, 0.0,
                                STOPPED, E_STOP)
            continue
        if slow:                     # too slow, but the slope cannot hold it: restart from rest
            vx, vy, vz, speed = 0.0, 0.0, 0.0, 0.0
            reversals[i] += 1
            if reversals[i] >= pit_reversals:
                state[i], reason[i] = STOPPED, R_PIT
                if record:
                    rec_n = _record(rec_f, rec_blk, rec_c, rec_n, i, t[i], px_, py_, pz_, vx, vy, vz, 0.0,
                                    STOPPED, E_STOP)
                continue
        gc = g * cosb
        gtx, gty, gtz = gc * n0, gc * n1, gc * n2 - g
        gt_norm = math.sqrt(gtx * gtx + gty * gty + gtz * gtz)
        if speed > 0:
            hx, hy, hz = vx / speed, vy / speed, vz / speed
        else:
            hx, hy, hz = gtx / gt_norm, gty / gt_norm, gtz / gt_norm
        hx, hy, hz = _nan_to_num(hx), _nan_to_num(hy), _nan_to_num(hz)
        fr = mu * g * cosb
        ax, ay, az = gtx - fr * hx, gty - fr * hy, gtz - fr * hz
        a_par = ax * hx + ay * hy + az * hz
        a_mag = math.sqrt(ax * ax + ay * ay + az * az)
        dt = 2 * h / (speed + math.sqrt(speed * speed + 2 * a_mag * h))     # at most one cell of path
        xlo, ylo = x0 + h * pxs[q], y0 + h * pys[q]
        t_hi = _first_crossing(ax, vx, _maximum(xlo + h - px_, 0.0))
        t_lo = _first_crossing(-ax, -vx, _maximum(px_ - xlo, 0.0))
        tx, ex = _fmin(t_hi, t_lo), (xlo + h if t_hi <= t_lo else xlo)
        t_hi = _first_crossing(ay, vy, _maximum(ylo + h - py_, 0.0))
        t_lo = _first_crossing(-ay, -vy, _maximum(py_ - ylo, 0.0))
        ty, ey = _fmin(t_hi, t_lo), (ylo + h if t_hi <= t_lo else ylo)
        t_stop = speed / -a_par if a_par < 0 else np.inf
        dt = _fmin(_fmin(dt, _fmin(tx, ty)), t_stop)
        halt = t_stop <= dt
        on_x = (tx <= dt) and not halt
        on_y = (ty <= dt) and not halt and not (tx <= dt)
        if not math.isfinite(dt):   # flat ground at rest: nothing moves
            dt = 0.0
        dt2 = dt * dt
        x1 = px_ + vx * dt + 0.5 * ax * dt2
        y1 = py_ + vy * dt + 0.5 * ay * dt2
        z1 = pz_ + vz * dt + 0.5 * az * dt2
        if on_x:
            x1 = ex
        if on_y:
            y1 = ey
        ux, uy, uz = vx + ax * dt, vy + ay * dt, vz + az * dt
        if halt:
            dd = ux * hx + uy * hy + uz * hz
            ux, uy, uz = ux - dd * hx, uy - dd * hy, uz - dd * hz
        t1 = t[i] + dt
        if not (x1 >= x0 and x1 <= xmax and y1 >= y0 and y1 <= ymax):
            t[i] = t1
            state[i], reason[i] = STOPPED, R_LEFT
            if record:
                rec_n = _record(rec_f, rec_blk, rec_c, rec_n, i, t1, px_, py_, pz_, ux, uy, uz, 0.0,
                                STOPPED, E_STOP)
            continue
        if math.sqrt(ux * ux + uy * uy + uz * uz) > 0:
            zs, m0, m1, m2, _, _, good = _surface_ahead(coef, valid, npx, npy, x0, y0, h, x1, y1, ux, uy)
        else:
            zs, m0, m1, m2, _, _, good = _surface_ahead(coef, valid, npx, npy, x0, y0, h, x1, y1, ax, ay)
        if not good:                 # the patch ahead has a nodata corner: stop before it
            state[i], reason[i] = STOPPED, R_NODATA
            if record:
                rec_n = _record(rec_f, rec_blk, rec_c, rec_n, i, t[i], px_, py_, pz_, vel[i, 0], vel[i, 1],
                                vel[i, 2], 0.0, STOPPED, E_STOP)
            continue
        # lifting the point onto a concave surface costs kinetic energy, so energy never increases
        rise = _maximum(zs - z1, 0.0)
        sp1 = math.sqrt(ux * ux + uy * uy + uz * uz)
        scale = math.sqrt(_maximum(sp1 * sp1 - 2 * g * rise, 0.0)) / sp1 if sp1 > 0 else 0.0
        ux, uy, uz = ux * scale, uy * scale, uz * scale
        z1 = zs
        vn = ux * m0 + uy * m1 + uz * m2
        if on_x:
            t_cross = h / abs(ux)
        elif on_y:
            t_cross = h / abs(uy)
        else:
            t_cross = dt
        takeoff = vn > g * m2 * t_cross
        wall = vn < -transition_velocity
        if not (takeoff or wall):
            ux, uy, uz = ux - vn * m0, uy - vn * m1, uz - vn * m2
        t[i] = t1
        pos[i, 0], pos[i, 1], pos[i, 2] = x1, y1, z1
        vel[i, 0], vel[i, 1], vel[i, 2] = ux, uy, uz
        late = t1 > max_time
        if record:
            rec_n = _record(rec_f, rec_blk, rec_c, rec_n, i, t1, x1, y1, z1, ux, uy, uz, 0.0,
                            STOPPED if late else ROLLING, E_STOP if late else E_ROLL)
        if late:
            state[i], reason[i] = STOPPED, R_MAXTIME
            continue
        if takeoff:
            _start_flight_one(i, x1, y1, z1, ux, uy, uz, state, pos, vel, p0, v0, t, tf0, tau, kx, ky, stepx,
                              stepy, tnx, tny, x0, y0, s, kx_max, ky_max)
        if wall:
            imp_ids[n_imp] = i
            imp_p[n_imp, 0], imp_p[n_imp, 1], imp_p[n_imp, 2] = x1, y1, z1
            imp_v[n_imp, 0], imp_v[n_imp, 1], imp_v[n_imp, 2] = ux, uy, uz
            imp_n[n_imp, 0], imp_n[n_imp, 1], imp_n[n_imp, 2] = m0, m1, m2
            n_imp += 1
    return n_imp, rec_n


# ---------------------------------------------------------------------------------------------- impacts
R_MAXIMPACTS = 6
E_IMPACT = 1


@njit(**_JIT)
def impact(ids, p, v, nrm, draws_n, draws_t, restitution_sd, cor_n, cor_t, nx, ny, pos, vel, t, state, reason,
           n_impacts, omega, radius, p0, v0, tf0, tau, kx, ky, stepx, stepy, tnx, tny, x0, y0, h, s, kx_max, ky_max,
           transition_velocity, max_time, max_impacts, record, rec_f, rec_blk, rec_c, rec_n):
    """Tracer._impact without a fragmentation model: rebound or rolling, then the limits. `draws_*` are the
    standard normals of the restitution scatter, drawn in the array code's order. Returns the points recorded."""
    for q in range(ids.shape[0]):
        i = ids[q]
        n_impacts[i] += 1
        px_, py_, pz_, vx, vy, vz = p[q, 0], p[q, 1], p[q, 2], v[q, 0], v[q, 1], v[q, 2]
        n0, n1, n2 = nrm[q, 0], nrm[q, 1], nrm[q, 2]
        pos[i, 0], pos[i, 1], pos[i, 2] = px_, py_, pz_
        vel[i, 0], vel[i, 1], vel[i, 2] = vx, vy, vz
        if record:
            rec_n = _record(rec_f, rec_blk, rec_c, rec_n, i, t[i], px_, py_, pz_, vx, vy, vz, 0.0, FLYING, E_IMPACT)
        ix = min(max(np.int64(math.floor((px_ - x0) / h + 0.5)), 0), nx - 1)
        iy = min(max(np.int64(math.floor((py_ - y0) / h + 0.5)), 0), ny - 1)
        cn, ct = cor_n[iy, ix], cor_t[iy, ix]
        if restitution_sd > 0:
            cn = cn * (1.0 + restitution_sd * draws_n[q])
            ct = ct * (1.0 + restitution_sd * draws_t[q])
        cn = _minimum(_maximum(cn, 0.0), 1.0)
        ct = _minimum(_maximum(ct, 0.0), 1.0)
        d = vx * n0 + vy * n1 + vz * n2
        vn = _minimum(d, 0.0)                     # into the ground
        tx, ty, tz = vx - d * n0, vy - d * n1, vz - d * n2
        vn_out = -cn * vn
        if vn_out < transition_velocity:
            state[i] = ROLLING
            ux, uy, uz = ct * tx, ct * ty, ct * tz
            vel[i, 0], vel[i, 1], vel[i, 2] = ux, uy, uz
            omega[i] = math.sqrt(ux * ux + uy * uy + uz * uz) / radius[i]
        else:
            _start_flight_one(i, px_, py_, pz_, ct * tx + vn_out * n0, ct * ty + vn_out * n1, ct * tz + vn_out * n2,
                              state, pos, vel, p0, v0, t, tf0, tau, kx, ky, stepx, stepy, tnx, tny, x0, y0, s,
                              kx_max, ky_max)
        over_time, over_impacts = t[i] > max_time, n_impacts[i] >= max_impacts
        for over, why in ((over_time, R_MAXTIME), (over_impacts, R_MAXIMPACTS)):
            if over:
                state[i], reason[i] = STOPPED, why
                if record:
                    rec_n = _record(rec_f, rec_blk, rec_c, rec_n, i, t[i], px_, py_, pz_, vel[i, 0], vel[i, 1],
                                    vel[i, 2], 0.0, STOPPED, E_STOP)
    return rec_n
