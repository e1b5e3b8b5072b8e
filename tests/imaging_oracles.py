"""Independent oracles for the imaging tests (no leopol optics code).

Fresnel: the textbook amplitude coefficients with N = n + ik and Snell's law in complex form;
|r|² does not depend on the sign convention of k, so this is independent of leopol's
``N = n − ik`` branch handling. The microfacet value is seed Eq. 2 written out:
``f00 = D(α) (Rs + Rp)/2 / (4 cos θi cos θr)`` with the Gaussian slope distribution of
physics.md §3.
"""

from __future__ import annotations

import numpy as np


def fresnel_rs_rp(cos_beta, n: float, k: float):
    """(Rs, Rp) at local incidence cos β for a medium of index n + ik (from vacuum)."""
    cb = np.asarray(cos_beta, dtype=float)
    N = complex(n, k)
    sin2 = 1.0 - cb * cb
    cos_t = np.sqrt(1.0 - sin2 / N**2 + 0j)
    rs = (cb - N * cos_t) / (cb + N * cos_t)
    rp = (N * cb - cos_t) / (N * cb + cos_t)
    return np.abs(rs) ** 2, np.abs(rp) ** 2


def closed_form_dop(k_s, k_v, n: float, k: float):
    """physics.md §5: |Rs − Rp|/(Rs + Rp) at β = ½ arccos(k_s·k_v)."""
    cos2b = np.clip(np.sum(np.asarray(k_s) * np.asarray(k_v), axis=-1), -1, 1)
    cb = np.sqrt(0.5 * (1 + cos2b))
    rs, rp = fresnel_rs_rp(cb, n, k)
    return np.abs(rs - rp) / (rs + rp)


def closed_form_dolp(cos_2beta, n, k):
    """physics.md §5: |Rs − Rp|/(Rs + Rp) at the local angle β (cos 2β = k_s·k_v), with
    N = n − ik and the Re ≥ 0 branch of the transmitted cosine; n, k may be arrays."""
    cb = np.cos(0.5 * np.arccos(np.clip(cos_2beta, -1, 1)))
    big_n = n - 1j * k
    w = np.sqrt(big_n**2 - (1 - cb**2) + 0j)
    w = np.where(w.real < 0, -w, w)
    rs = np.abs((cb - w) / (cb + w)) ** 2
    rp = np.abs((big_n**2 * cb - w) / (big_n**2 * cb + w)) ** 2
    return np.abs(rs - rp) / (rs + rp)


def priest_meier_f00(k_s, k_v, normal, n: float, k: float, sigma: float):
    """Seed Eq. 2, element 00, sr⁻¹ (0 where the facet is turned away)."""
    k_s, k_v, normal = (np.asarray(a, dtype=float) for a in (k_s, k_v, normal))
    ci = np.sum(k_s * normal, axis=-1)
    cr = np.sum(k_v * normal, axis=-1)
    cos2b = np.clip(np.sum(k_s * k_v, axis=-1), -1, 1)
    cb = np.sqrt(0.5 * (1 + cos2b))
    ca = (ci + cr) / (2 * cb)
    tan2 = (1 - ca**2) / ca**2
    d = np.exp(-tan2 / (2 * sigma**2)) / (2 * np.pi * sigma**2 * ca**4)
    rs, rp = fresnel_rs_rp(cb, n, k)
    f = d * 0.5 * (rs + rp) / (4 * ci * cr)
    return np.where((ci > 0) & (cr > 0), f, 0.0)


def aop_perpendicular_deg(k_s, k_v, x, y):
    """Angle (deg, (−90, 90]) of k_s × k_v in the basis (x, y), counter-clockwise from x."""
    e = np.cross(k_s, k_v)
    ang = np.degrees(np.arctan2(np.sum(e * y, axis=-1), np.sum(e * x, axis=-1)))
    ang = (ang + 90.0) % 180.0 - 90.0
    return np.where(ang == -90.0, 90.0, ang)


def angle_diff_deg(a, b):
    """Smallest difference between two orientations (mod 180°), degrees."""
    d = np.abs(np.asarray(a) - np.asarray(b)) % 180.0
    return np.minimum(d, 180.0 - d)


def slab_hit(origins, directions, center, half, rotation):
    """Analytic ray–box (slab) entry: (t, side index 0..5 in +x,−x,+y,−y,+z,−z order, or −1),
    for rays starting outside the oriented box. Also returns the distance of the entry point
    to the nearest box edge (for excluding edge ties)."""
    o = (np.asarray(origins) - center) @ rotation
    d = np.asarray(directions) @ rotation
    with np.errstate(divide="ignore", invalid="ignore"):
        t1 = (-half - o) / d
        t2 = (half - o) / d
    tn = np.minimum(t1, t2)
    tf = np.maximum(t1, t2)
    t_enter = np.max(tn, axis=1)
    t_exit = np.min(tf, axis=1)
    axis = np.argmax(tn, axis=1)
    hit = (t_enter <= t_exit) & (t_enter > 0)
    p = o + t_enter[:, None] * d
    sign = np.sign(p[np.arange(len(p)), axis])
    side = np.where(hit, 2 * axis + (sign < 0), -1)
    # distance to an edge: on the entry face, min over the two other axes of (half - |p|)
    other = np.abs(p) - half
    other[np.arange(len(p)), axis] = -np.inf
    edge_dist = -np.max(other, axis=1)
    return np.where(hit, t_enter, np.inf), side, edge_dist
