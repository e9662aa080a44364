"""The generators of the vehicle and device categories of :mod:`mva_tutorial.data.shapes`.

aero, car, display, phone, rifle, speaker and vessel (the furniture is in
:mod:`mva_tutorial.data.shapes.furniture`). Each ``category(rng, P)`` fills the
:class:`~mva_tutorial.data.shapes.parts.Parts` collector ``P`` from ``rng`` and returns the
symmetry type it built; :data:`mva_tutorial.data.shapes.registry.GENERATORS` maps category name
to generator.

Convention: the canonical frame of DESIGN.md section 1: z up, left-right axis y, front +x
(screens and drivers face +x; fuselage, barrel and hull run along x).
"""

from __future__ import annotations

import numpy as np

from .parts import ring, wings

# Each generator fills `P` (a `parts.Parts`) and returns its symmetry type. Random
# draws happen outside the `for s in (-1, 1)` mirror loops so that mirrored parts are exact
# copies.


def aero(rng, P):
    u = rng.uniform
    L = u(1.6, 2.6)
    r = u(0.045, 0.08) * L
    P.capsule("body", r, (-L / 2 + r, 0, 0), (L / 2 - r, 0, 0))
    span, chord = u(0.35, 0.6) * L, u(0.1, 0.28) * L
    sweep, tip = span * u(0.0, 0.9), chord * u(0.15, 0.7)
    xw, zw = L * u(-0.12, 0.1), 0.6 * r * int(rng.integers(-1, 2))  # low, mid or high wing
    wings(P, "wing", xw, zw, chord, tip, span, sweep, 0.25 * r, 0.3 * r)
    ct, hf = chord * u(0.4, 0.8), L * u(0.1, 0.22)
    xt, fsw = -L / 2 + 0.6 * ct + 0.5 * r, hf * u(0.3, 1.0)
    P.hull("fin", [(a, s * 0.12 * r, b) for a, b in ((xt + ct / 2, 0), (xt - ct / 2, 0),
                  (xt + ct / 2 - fsw, r + hf), (xt - fsw, r + hf)) for s in (-1, 1)])
    t_tail = rng.random() < 0.25
    wings(P, "wing", xt - (fsw if t_tail else 0), r + hf if t_tail else 0.2 * r, ct,
           0.5 * ct, span * u(0.25, 0.4), ct * u(0.0, 0.6), 0.2 * r, 0.2 * r)
    n_eng, re, le = int(rng.integers(0, 3)), r * u(0.35, 0.6), chord * u(0.5, 0.8)
    for i in range(n_eng):
        y = 0.3 * r + span * (0.35 if n_eng == 1 else 0.25 + 0.35 * i)
        x_le = xw + chord / 2 - sweep * (y - 0.3 * r) / span
        for s in (-1, 1):
            P.rod("engine", (x_le - 0.7 * le, s * y, zw - re), (x_le + 0.3 * le, s * y, zw - re),
                  re)
    return "reflect_y"

def car(rng, P):
    u = rng.uniform
    L = u(1.6, 2.4)
    W, rw, hb = L * u(0.36, 0.5), u(0.13, 0.22), u(0.22, 0.4)
    zb = rw * u(0.5, 0.9)
    P.box("body", (L, W, hb), (0, 0, zb + hb / 2))
    kind = int(rng.integers(4))  # sedan, hatchback, suv, pickup
    hc = u(0.2, 0.32) if kind < 2 else u(0.3, 0.45)
    lc = L * (u(0.4, 0.55) if kind != 3 else u(0.25, 0.35))
    xr = (-L / 2 + L * u(0.15, 0.25)) if kind == 0 else (-L / 2 + 0.03 * L) if kind < 3 else \
        -L * u(0.05, 0.15)
    sf, sr = hc * u(0.6, 1.4), hc * (u(0.05, 0.3) if kind in (2, 3) else u(0.3, 1.0))
    wc, zt = W * u(0.8, 0.95) / 2, zb + hb
    P.hull("cabin", [(x, s * wc, z) for s in (-1, 1) for x, z in
                     ((xr, zt), (xr + lc, zt), (xr + sr, zt + hc), (xr + lc - sf, zt + hc))])
    xw, ww = L / 2 - L * u(0.16, 0.24), u(0.1, 0.16)
    for x in (-xw, xw):
        for s in (-1, 1):
            y = s * (W / 2 - ww / 2 + 0.03)
            P.rod("wheel", (x, y - ww / 2, rw), (x, y + ww / 2, rw), rw)
            P.rod("hub", (x, y - ww / 2 - 0.005, rw), (x, y + ww / 2 + 0.005, rw), 0.5 * rw)
    tb, hbm = u(0.03, 0.08), hb * u(0.2, 0.4)
    for s in (-1, 1):
        P.box("bumper", (tb, W * 0.96, hbm), (s * (L / 2 + tb / 2 - 0.01), 0, zb + hbm / 2 + 0.02))
    wl, hl = W * u(0.12, 0.22), hb * u(0.12, 0.25)
    for s in (-1, 1):
        P.box("light", (0.03, wl, hl), (L / 2 + 0.005, s * (W / 2 - wl / 2 - 0.04), zt - hl))
    if rng.random() < 0.5:  # side mirrors
        for s in (-1, 1):
            P.box("body", (0.04, 0.08, 0.05), (xr + lc - sf * 0.8, s * (wc + 0.04), zt + 0.05))
    if kind < 3 and rng.random() < 0.3:  # rear spoiler
        P.box("bumper", (0.1, W * 0.9, 0.02), (-L / 2 + 0.06, 0, zt + 0.08))
        for s in (-1, 1):
            P.box("bumper", (0.03, 0.03, 0.09), (-L / 2 + 0.06, s * W * 0.35, zt + 0.035))
    return "reflect_y"

def display(rng, P):
    u = rng.uniform
    W = u(0.5, 1.2)
    hs, tb, b = W * u(0.5, 0.75), u(0.02, 0.06), u(0.01, 0.04)
    kind = int(rng.integers(3))  # neck + box base, neck + round base, two feet
    zc = hs / 2 + (u(0.05, 0.12) if kind == 2 else u(0.15, 0.35))
    P.box("frame", (tb, W, hs), (0, 0, zc))
    P.box("screen", (0.01, W - 2 * b, hs - 2 * b), (tb / 2 + 0.003, 0, zc))
    if rng.random() < 0.5:  # back housing
        P.box("frame", (tb * u(1, 2), W * u(0.4, 0.7), hs * u(0.4, 0.7)), (-tb, 0, zc))
    bt = u(0.01, 0.03)
    if kind == 2:
        fw, fd = u(0.03, 0.08), u(0.12, 0.25)
        for s in (-1, 1):
            P.box("stand", (fd, fw, bt), (0, s * (W / 2 - 0.1), bt / 2))
            P.box("stand", (0.03, fw, zc - hs / 2 + 0.02),
                  (0, s * (W / 2 - 0.1), (zc - hs / 2) / 2))
        return "reflect_y"
    xn, tn, wn = -tb / 2 - 0.02, u(0.02, 0.05), u(0.04, 0.12)
    P.box("stand", (tn, wn, zc), (xn, 0, zc / 2))
    if kind == 0:
        P.box("stand", (u(0.15, 0.3), u(0.2, 0.45) * W, bt), (xn + 0.03, 0, bt / 2))
    else:
        P.rod("stand", (xn + 0.03, 0, 0), (xn + 0.03, 0, bt), u(0.08, 0.16))
    return "reflect_y"

def speaker(rng, P):
    u = rng.uniform
    if rng.random() < 0.25:  # cylindrical, driver on top
        r, h = u(0.1, 0.25), u(0.2, 0.8)
        P.rod("body", (0, 0, 0.02), (0, 0, h), r)
        P.rod("driver", (0, 0, h), (0, 0, h + 0.01), r * u(0.5, 0.85))
        P.rod("base", (0, 0, 0), (0, 0, 0.03), r * u(0.8, 1.05))
        if rng.random() < 0.5:
            P.rod("base", (0, 0, h * 0.4), (0, 0, h * 0.6), r * 1.02)
        return "rot_cont_z"
    kind = int(rng.integers(3))  # tower, bookshelf, soundbar
    D, W, H = ((u(0.25, 0.4), u(0.2, 0.35), u(0.7, 1.2)), (u(0.2, 0.3), u(0.15, 0.3),
               u(0.25, 0.45)), (u(0.08, 0.14), u(0.8, 1.2), u(0.08, 0.14)))[kind]
    P.box("body", (D, W, H), (0, 0, H / 2))
    x, rmax = D / 2, 0.42 * min(W, H)
    if kind == 2:
        n, rd = int(rng.integers(1, 3)), 0.35 * H
        spots = [(s * W * (0.15 + 0.3 * k / max(n - 1, 1)), H / 2, rd)
                 for k in range(n) for s in (-1, 1)]
    else:
        n = int(rng.integers(1, 4))
        rads = [rmax * u(0.25, 0.4)] + [rmax * u(0.6, 1.0)] * (n - 1)  # tweeter on top
        zs, top = [], H - 0.03
        for rd in rads:
            zs.append(top - rd)
            top -= 2 * rd + 0.03
        spots = [(0, z, rd) for z, rd in zip(zs, rads) if z - rd > 0.01]
    for y, z, rd in spots:
        P.rod("driver", (x - 0.01, y, z), (x + 0.015, y, z), rd)
        P.rod("cap", (x, y, z), (x + 0.025, y, z), rd * 0.35)
    if kind < 2 and rng.random() < 0.5:
        P.rod("cap", (x - 0.01, 0, 0.06), (x + 0.012, 0, 0.06), 0.025)  # bass port
    return "reflect_y"

def rifle(rng, P):
    u = rng.uniform
    lr, hr, wr = u(0.25, 0.4), u(0.06, 0.1), u(0.04, 0.06)
    lb, rb = u(0.5, 1.0), u(0.012, 0.022)
    P.box("metal", (lr, wr, hr), (0, 0, 0))
    P.rod("metal", (lr / 2 - 0.01, 0, 0.2 * hr), (lr / 2 + lb, 0, 0.2 * hr), rb)
    if rng.random() < 0.6:  # handguard
        lh = lb * u(0.3, 0.6)
        P.rod("wood", (lr / 2 - 0.01, 0, 0.1 * hr), (lr / 2 + lh, 0, 0.1 * hr), hr * u(0.35, 0.5))
    ls, drop, hs, ws = u(0.25, 0.4), u(0.0, 0.08), u(0.08, 0.14), wr * u(0.8, 1.1)
    P.hull("wood", [(x, s * ws / 2, z) for s in (-1, 1) for x, z in ((-lr / 2 + 0.01, hr / 2),
                    (-lr / 2 + 0.01, -hr / 2), (-lr / 2 - ls, hr / 2 - drop),
                    (-lr / 2 - ls, hr / 2 - drop - hs))])
    gx, gl = -lr / 2 + u(0.03, 0.08), u(0.08, 0.12)
    P.hull("wood", [(x, s * wr * 0.4, z) for s in (-1, 1) for x, z in ((gx, -hr / 2 + 0.01),
                    (gx + 0.04, -hr / 2 + 0.01), (gx - 0.04, -hr / 2 - gl),
                    (gx - 0.0, -hr / 2 - gl))])
    if rng.random() < 0.8:
        mx, ml, mw, slant = lr * u(0.0, 0.3), u(0.1, 0.25), u(0.04, 0.06), u(0.0, 0.08)
        P.hull("mag", [(x, s * wr * 0.35, z) for s in (-1, 1) for x, z in (
            (mx - mw / 2, 0), (mx + mw / 2, 0), (mx - mw / 2 + slant, -hr / 2 - ml),
            (mx + mw / 2 + slant, -hr / 2 - ml))])
    if rng.random() < 0.5:
        rs, lsc, zs = u(0.015, 0.025), u(0.2, 0.35), hr / 2 + u(0.03, 0.05)
        P.rod("scope", (-lsc / 2, 0, zs), (lsc / 2, 0, zs), rs)
        P.rod("scope", (lsc / 2, 0, zs), (lsc / 2 + 0.05, 0, zs), rs, rs * 1.5)
        for x in (-lsc / 4, lsc / 4):
            P.box("metal", (0.02, 0.02, zs - hr / 2 + 0.01), (x, 0, (zs + hr / 2) / 2))
    return "reflect_y"

def phone(rng, P):
    """Rounded slab with the screen on +x, optional home button, back camera, side buttons.

    Always ``reflect_y``, buttons or not: with the screen on +x a half turn about z swaps
    front and back, so a phone is never ``rot2_z`` (DESIGN.md's table says otherwise).
    """
    u = rng.uniform
    H = u(1.2, 1.6)
    W, T = H * u(0.42, 0.55), H * u(0.04, 0.09)
    rc, m = W * u(0.05, 0.22), W * u(0.03, 0.08)
    corners = [(y, z) for y in (-1, 1) for z in (-1, 1)]
    P.hull("body", np.vstack([ring((0, y * (W / 2 - rc), z * (H / 2 - rc)), (1, 0, 0), rc)
                              + (s * T / 2, 0, 0) for y, z in corners for s in (-1, 1)]))
    bot, top = m * u(1.0, 4.0), m * u(1.0, 3.0)
    P.box("screen", (0.01, W - 2 * m, H - bot - top), (T / 2 + 0.002, 0, (bot - top) / 2))
    if bot > 2.5 * m:  # home button in the bottom bezel
        P.rod("button", (T / 2 - 0.01, 0, -H / 2 + bot / 2), (T / 2 + 0.006, 0, -H / 2 + bot / 2),
              min(0.3 * bot, 0.2 * W))
    if rng.random() < 0.7:  # camera on the back
        rcam, zc = W * u(0.06, 0.12), H / 2 - W * u(0.12, 0.25)
        P.rod("camera", (-T / 2 + 0.01, 0, zc), (-T / 2 - 0.01, 0, zc), rcam)
    if rng.random() < 0.7:  # side buttons, mirrored on both sides (kept reflect_y)
        n, lb = int(rng.integers(1, 3)), H * u(0.05, 0.12)
        for k in range(n):
            for s in (-1, 1):
                P.box("button", (T * 0.4, 0.02, lb), (0, s * W / 2, H * (0.25 - 0.15 * k)))
    return "reflect_y"

def vessel(rng, P):
    u = rng.uniform
    L = u(1.5, 2.5)
    W, dh, xs, p = L * u(0.2, 0.35), u(0.12, 0.25), L * u(-0.1, 0.25), u(0.5, 2.0)
    pts = []
    for x in np.linspace(-L / 2, L / 2, 11):
        hw = W / 2 * (1 - ((x - xs) / (L / 2 - xs)) ** 2 if x > xs else 1.0)
        d = dh * (0.85 if x < xs else 1.0 - 0.5 * ((x - xs) / (L / 2 - xs)) ** 2)
        for phi in np.linspace(0, np.pi, 9):
            pts.append((x, max(hw, 0.01) * np.cos(phi), -d * np.sin(phi) ** (1 / p)))
    P.hull("hull", pts)
    kind = int(rng.integers(3))  # motor boat, sail boat, ship
    xc, n = L * u(-0.25, 0.05), int(rng.integers(1, 4)) if kind != 1 else 1
    lc, wc, hc, z = L * u(0.15, 0.35), W * u(0.4, 0.8), u(0.08, 0.18), 0.0
    for _ in range(n):
        P.box("cabin", (lc, wc, hc + 0.01), (xc, 0, z + hc / 2))
        z, lc, wc = z + hc, lc * u(0.5, 0.85), wc * u(0.7, 0.95)
    if kind == 1:
        hm, xm = L * u(0.5, 0.9), L * u(0.0, 0.2)
        P.rod("mast", (xm, 0, 0), (xm, 0, hm), 0.012)
        lsl = L * u(0.3, 0.55)
        P.hull("sail", [(x, s * 0.004, zz) for s in (-1, 1) for x, zz in
                        ((xm - 0.015, 0.1), (xm - 0.015, hm * 0.95), (xm - lsl, 0.1))])
        P.rod("mast", (xm, 0, 0.09), (xm - lsl, 0, 0.09), 0.01)
        if rng.random() < 0.5:  # jib
            P.hull("sail", [(x, s * 0.004, zz) for s in (-1, 1) for x, zz in
                            ((xm + 0.015, 0.08), (xm + 0.015, hm * 0.8), (L / 2 * 0.8, 0.08))])
    elif kind == 2:
        for k in range(int(rng.integers(1, 3))):
            xf = xc - 0.12 * k
            P.rod("funnel", (xf, 0, z - 0.02), (xf - 0.03, 0, z + u(0.1, 0.2)), W * 0.1)
    elif rng.random() < 0.6:
        P.rod("mast", (xc, 0, z - 0.01), (xc - 0.03, 0, z + u(0.1, 0.3)), 0.01)
    return "reflect_y"
