"""The same first analysis written the obvious ways, as a user might instead (issue: peers).

``loop_analysis``: NumPy with Python loops over triangles and a dense solve, as a 2000s
implementation would. ``vectorised_analysis``: NumPy vectorised with scipy.sparse and spsolve.
Both compute the paper's truss model from rest and return the separation eigenvalue of every
node, so the fracture node (argmax) and eigenvalue can be checked against warp-paper's.
"""

from __future__ import annotations

import numpy as np


def loop_analysis(pos, tri, fixed, load, E, A, t) -> np.ndarray:
    n = len(pos)
    K = np.zeros((2 * n, 2 * n))
    for e in tri:
        for a, b in ((e[0], e[1]), (e[1], e[2]), (e[2], e[0])):
            d = pos[b] - pos[a]
            L = np.hypot(d[0], d[1])
            nn = np.outer(d, d) / (L * L) * (E * A / L)
            for i, j, s in ((a, a, 1), (b, b, 1), (a, b, -1), (b, a, -1)):
                K[2 * i:2 * i + 2, 2 * j:2 * j + 2] += s * nn
    free = np.repeat(~fixed, 2)
    u = np.zeros(2 * n)
    u[free] = np.linalg.solve(K[np.ix_(free, free)], load.reshape(-1)[free])
    u = u.reshape(-1, 2)
    f_plus = [[] for _ in range(n)]
    f_minus = [[] for _ in range(n)]
    for e in tri:
        x = pos[e]
        beta = np.linalg.inv(np.vstack([x.T, np.ones(3)]))
        area = 0.5 * np.linalg.det(np.vstack([x.T, np.ones(3)]))
        sigma = np.zeros((2, 2))
        for a, b in ((0, 1), (1, 2), (2, 0)):
            d = x[b] - x[a]
            L = np.hypot(d[0], d[1])
            nv = d / L
            sigma += E * A * (nv @ (u[e[b]] - u[e[a]])) * np.outer(nv, nv)
        sigma /= area * t
        w, v = np.linalg.eigh(sigma)
        sp = sum(max(w[k], 0) * np.outer(v[:, k], v[:, k]) for k in range(2))
        sm = sigma - sp
        for i in range(3):
            f_plus[e[i]].append(-area * t * sp @ beta[i, :2])
            f_minus[e[i]].append(-area * t * sm @ beta[i, :2])

    def m(a):
        L = np.hypot(a[0], a[1])
        return np.outer(a, a) / L if L > 0 else np.zeros((2, 2))

    value = np.zeros(n)
    for i in range(n):
        zeta = 0.5 * (-m(sum(f_plus[i])) + sum(m(f) for f in f_plus[i])
                      + m(sum(f_minus[i])) - sum(m(f) for f in f_minus[i]))
        value[i] = np.linalg.eigvalsh(zeta)[1]
    return value


def _mnorm(f):
    L = np.linalg.norm(f, axis=-1)[..., None, None]
    out = f[..., :, None] * f[..., None, :]
    return np.divide(out, L, out=np.zeros_like(out), where=L > 0)


def vectorised_analysis(pos, tri, fixed, load, E, A, t) -> np.ndarray:
    import scipy.sparse as sp
    from scipy.sparse.linalg import spsolve

    n = len(pos)
    a = tri.reshape(-1)
    b = tri[:, [1, 2, 0]].reshape(-1)
    d = pos[b] - pos[a]
    L = np.linalg.norm(d, axis=1)
    k = (E * A / L)[:, None, None] * (d[:, :, None] * d[:, None, :]) / (L * L)[:, None, None]
    dof_a = 2 * a[:, None] + np.arange(2)
    dof_b = 2 * b[:, None] + np.arange(2)
    rows, cols, vals = [], [], []
    for ri, ci, s in ((dof_a, dof_a, 1), (dof_b, dof_b, 1), (dof_a, dof_b, -1), (dof_b, dof_a, -1)):
        rows.append(np.repeat(ri, 2, axis=1).reshape(-1))
        cols.append(np.tile(ci, (1, 2)).reshape(-1))
        vals.append(s * k.reshape(-1))
    entries = (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols)))
    K = sp.coo_matrix(entries, shape=(2 * n, 2 * n)).tocsr()
    free = np.flatnonzero(np.repeat(~fixed, 2))
    u = np.zeros(2 * n)
    u[free] = spsolve(K[free][:, free].tocsc(), load.reshape(-1)[free])
    u = u.reshape(-1, 2)
    x = pos[tri]
    area = 0.5 * ((x[:, 1, 0] - x[:, 0, 0]) * (x[:, 2, 1] - x[:, 0, 1])
                  - (x[:, 1, 1] - x[:, 0, 1]) * (x[:, 2, 0] - x[:, 0, 0]))
    nv = (d / L[:, None]).reshape(-1, 3, 2)
    du = (u[b] - u[a]).reshape(-1, 3, 2)
    strain = np.einsum("tki,tki->tk", nv, du)
    sigma = E * A * np.einsum("tk,tki,tkj->tij", strain, nv, nv) / (area * t)[:, None, None]
    w, v = np.linalg.eigh(sigma)
    sp_ = np.einsum("tk,tik,tjk->tij", np.maximum(w, 0), v, v)
    sm_ = sigma - sp_
    g = np.stack([x[:, 1] - x[:, 2], x[:, 2] - x[:, 0], x[:, 0] - x[:, 1]], axis=1)[..., ::-1] * [1, -1]
    g = g / (2 * area)[:, None, None]  # grad N_i = perp(x_j - x_k) / (2 s)
    fp = -(area * t)[:, None, None] * np.einsum("tij,tkj->tki", sp_, g)
    fm = -(area * t)[:, None, None] * np.einsum("tij,tkj->tki", sm_, g)
    idx = tri.reshape(-1)
    Fp, Fm, Mp, Mm = np.zeros((n, 2)), np.zeros((n, 2)), np.zeros((n, 2, 2)), np.zeros((n, 2, 2))
    np.add.at(Fp, idx, fp.reshape(-1, 2))
    np.add.at(Fm, idx, fm.reshape(-1, 2))
    np.add.at(Mp, idx, _mnorm(fp.reshape(-1, 2)))
    np.add.at(Mm, idx, _mnorm(fm.reshape(-1, 2)))
    zeta = 0.5 * (-_mnorm(Fp) + Mp + _mnorm(Fm) - Mm)
    return np.linalg.eigvalsh(zeta)[:, 1]
