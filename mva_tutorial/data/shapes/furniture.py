"""The generators of the furniture categories of :mod:`mva_tutorial.data.shapes`.

bench, cabinet, chair, lamp, sofa and table; each ``category(rng, P)`` fills the
:class:`~mva_tutorial.data.shapes.parts.Parts` collector ``P`` from ``rng`` and returns the
symmetry type it built. Registered in :data:`mva_tutorial.data.shapes.registry.GENERATORS`.

Convention: the canonical frame of DESIGN.md section 1: z up, left-right axis y, front +x
(backrests on -x, doors on +x).
"""

from __future__ import annotations

import numpy as np

from .parts import pick

# Each generator fills `P` (a `parts.Parts`) and returns its symmetry type. Random
# draws happen outside the `for s in (-1, 1)` mirror loops so that mirrored parts are exact
# copies.


def bench(rng, P):
    u = rng.uniform
    L, D, H, T, i = u(1.2, 2.2), u(0.35, 0.6), u(0.4, 0.5), u(0.04, 0.08), u(0.03, 0.12)
    P.box("seat", (D, L, T), (0, 0, H - T / 2))
    if rng.random() < 0.35:  # two side panels
        w, d = u(0.03, 0.08), D * u(0.7, 1.0)
        for s in (-1, 1):
            P.box("leg", (d, w, H - T), (0, s * (L / 2 - i - w / 2), (H - T) / 2))
    else:
        n, w, round_leg = 2 + int(rng.random() < 0.4), u(0.03, 0.07), rng.random() < 0.5
        for x in (-(D / 2 - i), D / 2 - i):
            for y in np.linspace(-1, 1, n) * (L / 2 - i):
                if round_leg:
                    P.rod("leg", (x, y, 0), (x, y, H - T), w / 2)
                else:
                    P.box("leg", (w, w, H - T), (x, y, (H - T) / 2))
    if rng.random() < 0.5:
        return "rot2_z"
    hb, gap, tb, lean = u(0.2, 0.45), u(0.03, 0.15), u(0.03, 0.06), u(0.0, 0.12)
    P.slab("back", -D / 2, -D / 2 + tb, 0, L / 2 * u(0.9, 1.0), H + gap, H + gap + hb, lean)
    for s in (-1, 1):
        P.slab("back", -D / 2, -D / 2 + tb, s * (L / 2 - i), 0.025, H - T, H + gap + 0.5 * hb,
               lean * (gap + 0.5 * hb + T) / hb)
    return "reflect_y"

def cabinet(rng, P):
    u = rng.uniform
    D, W, H, pl = u(0.35, 0.6), u(0.4, 1.2), u(0.5, 1.8), u(0.03, 0.1)
    P.box("body", (D, W, H), (0, 0, pl + H / 2))
    P.box("plinth", (D - 0.05, W - 0.05, pl + 0.01), (-0.01, 0, (pl + 0.01) / 2))
    if rng.random() < 0.5:
        P.box("top", (D + 0.04, W + 0.04, 0.03), (0.01, 0, pl + H + 0.015))
    g, td, fx = 0.012, 0.02, D / 2 + 0.005
    z0, z1, layout = pl + g, pl + H - g, int(rng.integers(4))
    if layout < 2:  # one door or a pair
        rows = [(z0, z1, layout + 1)]
    elif layout == 2:  # a stack of drawers
        e = np.linspace(z0, z1 + g, int(rng.integers(2, 6)) + 1)
        rows = [(a, b - g, 1) for a, b in zip(e[:-1], e[1:])]
    else:  # drawers on top of a pair of doors
        n, hd = int(rng.integers(1, 3)), (z1 - z0) * u(0.12, 0.22)
        rows = [(z1 - (k + 1) * hd + g, z1 - k * hd, 1) for k in range(n)]
        rows.append((z0, z1 - n * hd, 2))
    knob, hw = rng.random() < 0.4, u(0.08, 0.2)

    def handle(y, z, vertical):
        x = D / 2 + td
        if knob:
            P.rod("handle", (x - 0.01, y, z), (x + 0.025, y, z), 0.015)
        else:
            P.box("handle", (0.03, 0.02, hw) if vertical else (0.03, hw, 0.02), (x + 0.005, y, z))

    for za, zb, nc in rows:
        zc, hgt = (za + zb) / 2, zb - za
        if nc == 1:
            P.box("door", (td, W - 2 * g, hgt), (fx, 0, zc))
            handle(0, zc if hgt < 0.35 else zb - min(0.12, 0.15 * hgt), False)
        else:
            wd = W / 2 - 1.5 * g
            for s in (-1, 1):
                P.box("door", (td, wd, hgt), (fx, s * (g / 2 + wd / 2), zc))
                handle(s * (g / 2 + 0.05), zc, True)
    return "reflect_y"

def chair(rng, P):
    u = rng.uniform
    if rng.random() < 0.2:  # stool without back
        H, kind, t = u(0.45, 0.75), int(rng.integers(3)), u(0.03, 0.07)
        s, a, w = u(0.3, 0.45), u(0.1, 0.18), u(0.025, 0.05)
        if kind == 0:
            P.box("seat", (s, s, t), (0, 0, H - t / 2))
        else:
            P.rod("seat", (0, 0, H - t), (0, 0, H), s / 2)
        if kind < 2:  # four legs, splayed
            for x, y in ((1, 0), (0, 1), (-1, 0), (0, -1)) if kind == 1 else \
                    ((1, 1), (-1, 1), (-1, -1), (1, -1)):
                P.rod("leg", (x * (a + 0.05), y * (a + 0.05), 0), (x * a, y * a, H - t), w / 2)
            if rng.random() < 0.5:
                P.rod("ring", (0, 0, H * 0.3), (0, 0, H * 0.3 + 0.02), a + 0.04)
            return "rot4_z"
        P.rod("leg", (0, 0, 0), (0, 0, H - t), w)
        P.rod("ring", (0, 0, 0), (0, 0, 0.03), u(0.15, 0.25), u(0.08, 0.15))
        return "rot_cont_z"
    H, sx, sy, t = u(0.4, 0.5), u(0.4, 0.55), u(0.4, 0.6), u(0.03, 0.08)
    P.box("seat", (sx, sy, t), (0, 0, H - t / 2))
    if rng.random() < 0.25:  # swivel chair: pole, five-star base, casters
        P.rod("leg", (0, 0, 0.08), (0, 0, H - t), 0.03)
        arm = u(0.22, 0.32)
        for k in range(5):
            c, sn = np.cos(2 * np.pi * k / 5), np.sin(2 * np.pi * k / 5)
            P.rod("leg", (0, 0, 0.08), (arm * c, arm * sn, 0.06), 0.02)
            P.sphere("ring", 0.03, (arm * c, arm * sn, 0.03))
    else:
        i, w, round_leg = u(0.02, 0.06), u(0.025, 0.05), rng.random() < 0.5
        for x in (-(sx / 2 - i), sx / 2 - i):
            for y in (-(sy / 2 - i), sy / 2 - i):
                if round_leg:
                    P.rod("leg", (x, y, 0), (x, y, H - t), w / 2)
                else:
                    P.box("leg", (w, w, H - t), (x, y, (H - t) / 2))
    hb, tb, lean, gap = u(0.3, 0.6), u(0.03, 0.07), u(0.0, 0.15), u(0.0, 0.15)
    if rng.random() < 0.6:  # solid back
        P.slab("back", -sx / 2, -sx / 2 + tb, 0, sy / 2 * u(0.7, 1.0), H + gap, H + hb, lean)
    else:  # slats and a top rail
        n = int(rng.integers(2, 6))
        for y in np.linspace(-1, 1, n) * sy * 0.35:
            P.slab("back", -sx / 2, -sx / 2 + tb * 0.6, y, 0.02, H, H + hb * 0.8, lean * 0.8)
        P.slab("back", -sx / 2 - lean * 0.8, -sx / 2 + tb - lean * 0.8, 0, sy / 2 * 0.9,
               H + hb * 0.8, H + hb, lean * 0.2)
    for s in (-1, 1):  # back posts
        P.slab("back", -sx / 2, -sx / 2 + tb, s * (sy / 2 - 0.03), 0.02, H - t, H + 0.5 * hb,
               lean * (0.5 * hb + t) / hb)
    if rng.random() < 0.35:
        ha, la = u(0.15, 0.25), sx * u(0.6, 0.9)
        for s in (-1, 1):
            P.box("arm", (0.03, 0.03, ha), (sx / 2 - 0.08, s * (sy / 2 - 0.02), H + ha / 2))
            P.box("arm", (la, 0.05, 0.03), (sx / 2 - la / 2, s * (sy / 2 - 0.02), H + ha))
    return "reflect_y"

def lamp(rng, P):
    u = rng.uniform
    rb, tb, hp, rp = u(0.08, 0.22), u(0.02, 0.06), u(0.35, 1.6), u(0.008, 0.02)
    P.rod("base", (0, 0, 0), (0, 0, tb), rb, rb * u(0.5, 1.0))
    P.rod("pole", (0, 0, tb), (0, 0, hp), rp)
    rs, hs = u(0.1, 0.3), u(0.12, 0.3)
    if rng.random() < 0.7:
        kind = int(rng.integers(3))  # cone, drum, globe
        if kind < 2:
            r1 = rs * (u(0.35, 0.7) if kind == 0 else u(0.9, 1.0))
            P.rod("shade", (0, 0, hp - 0.4 * hs), (0, 0, hp + 0.6 * hs), rs, r1)
        else:
            P.sphere("shade", rs * 0.6, (0, 0, hp + rs * 0.4))
        if rng.random() < 0.5:
            P.sphere("bulb", 0.02, (0, 0, hp + (0.6 * hs if kind < 2 else rs) + 0.02))
        return "rot_cont_z"
    d, n = pick(rng, (-1.0, 1.0)), int(rng.integers(1, 3))  # arm to one side, 1-2 segments
    p = np.array([0.0, 0.0, hp])
    for _ in range(n):
        la, ang = u(0.2, 0.5), np.radians(u(-30, 45))
        q = p + la * np.array([d * np.cos(ang), 0.0, np.sin(ang)])
        P.rod("pole", p, q, rp)
        P.sphere("pole", rp * 1.5, q)
        p = q
    P.rod("shade", p + (0, 0, 0.02), p - (0, 0, hs), rs * 0.3, rs * 0.8)
    return "reflect_y"

def sofa(rng, P):
    u = rng.uniform
    W, D, hs, hf = u(1.2, 2.4), u(0.7, 1.0), u(0.35, 0.45), u(0.0, 0.12)
    aw, ah, tb, hk = u(0.08, 0.25), u(0.05, 0.3), u(0.1, 0.25), u(0.25, 0.5)
    if hf > 0.03:
        for x in (-(D / 2 - 0.06), D / 2 - 0.06):
            for y in (-(W / 2 - 0.06), W / 2 - 0.06):
                P.rod("leg", (x, y, 0), (x, y, hf + 0.01), 0.025, 0.018)
    ct = u(0.08, 0.15)
    P.box("frame", (D, W, hs - ct - hf), (0, 0, (hs - ct + hf) / 2))
    for s in (-1, 1):
        P.box("frame", (D, aw, hs + ah - hf), (0, s * (W / 2 - aw / 2), (hs + ah + hf) / 2))
    P.slab("frame", -D / 2, -D / 2 + tb, 0, W / 2, hf, hs + hk, u(0.0, 0.1))
    n, inner = int(rng.integers(1, 4)), W - 2 * aw
    cw = inner / n
    for k in range(n):
        y = -inner / 2 + cw * (k + 0.5)
        P.box("cushion", (D - tb - 0.02, cw - 0.01, ct + 0.01), (tb / 2 + 0.01, y, hs - ct / 2))
    if rng.random() < 0.5:
        for k in range(n):
            y = -inner / 2 + cw * (k + 0.5)
            P.box("cushion", (0.12, cw - 0.01, hk * 0.7), (-D / 2 + tb + 0.05, y, hs + hk * 0.35))
    return "reflect_y"

def table(rng, P):
    u = rng.uniform
    H, t, kind = u(0.4, 0.8), u(0.02, 0.06), int(rng.integers(3))  # square, rect, round
    a = u(0.3, 0.6)
    b = a if kind != 1 else a * u(1.5, 2.5)  # half sizes in x and y (long along y)
    if kind == 2:
        P.rod("top", (0, 0, H - t), (0, 0, H), a)
    else:
        P.box("top", (2 * a, 2 * b, t), (0, 0, H - t / 2))
    legs, w = int(rng.integers(2)), u(0.025, 0.06)  # corner legs or pedestal
    if legs == 0:
        i = u(0.03, 0.1) + w
        taper, splay = u(0.5, 1.0), u(0.0, 0.05)
        ca, cb = (a - i, b - i) if kind < 2 else ((a - i) / np.sqrt(2),) * 2
        for x, y in ((1, 1), (-1, 1), (-1, -1), (1, -1)):
            P.rod("leg", (x * (ca + splay), y * (cb + splay), 0), (x * ca, y * cb, H - t),
                  w * taper / 2, w / 2)
        if rng.random() < 0.35:
            hsh, ta = H * u(0.2, 0.4), 0.02
            if kind == 2:
                P.rod("shelf", (0, 0, hsh), (0, 0, hsh + ta), ca + 0.02)
            else:
                P.box("shelf", (2 * ca + 0.02, 2 * cb + 0.02, ta), (0, 0, hsh))
        return ("rot4_z", "rot2_z", "rot4_z")[kind]
    if kind == 1 and rng.random() < 0.5:  # two pedestals or side panels at +-y
        for s in (-1, 1):
            P.box("leg", (a, 0.04, H - t), (0, s * b * 0.7, (H - t) / 2))
            P.box("leg", (1.6 * a, 0.08, 0.04), (0, s * b * 0.7, 0.02))
        return "rot2_z"
    P.rod("leg", (0, 0, 0), (0, 0, H - t), 1.5 * w)
    rf = min(a, b) * u(0.5, 0.9)
    if kind == 2 and rng.random() < 0.7:
        P.rod("leg", (0, 0, 0), (0, 0, 0.03), rf, rf * u(0.5, 1.0))
        return "rot_cont_z"
    for d in ((1, 0), (0, 1), (-1, 0), (0, -1)):
        P.rod("leg", (0, 0, 0.04), (d[0] * rf, d[1] * rf * (b / a if kind == 1 else 1), 0.02), w)
    return ("rot4_z", "rot2_z", "rot4_z")[kind]
