"""Float64 NumPy references of every kernel, written from docs/method.md sections 2-6 independently of
the Warp code (loops over triangles, explicit formulas), and helpers for random test meshes."""

from __future__ import annotations

import numpy as np


def shape_gradients(x: np.ndarray):
    """x: (3, 2) -> (grads (3, 2), area) via beta = [X; 1 1 1]^-1 (docs/method.md section 5)."""
    beta = np.linalg.inv(np.vstack([x.T, np.ones(3)]))
    area = 0.5 * np.linalg.det(np.vstack([x.T, np.ones(3)]))
    return beta[:, :2], area


def element_stiffness(x: np.ndarray, E, A, t, nu, model: str) -> np.ndarray:
    """(6, 6) element stiffness at positions x (3, 2)."""
    K = np.zeros((6, 6))
    if model == "truss":
        for a, b in ((0, 1), (1, 2), (2, 0)):
            d = x[b] - x[a]
            L = np.linalg.norm(d)
            n = d / L
            k = E * A / L * np.outer(n, n)
            for i, j, sgn in ((a, a, 1), (b, b, 1), (a, b, -1), (b, a, -1)):
                K[2 * i:2 * i + 2, 2 * j:2 * j + 2] += sgn * k
        return K
    g, area = shape_gradients(x)
    B = np.zeros((3, 6))
    for i in range(3):
        B[0, 2 * i], B[1, 2 * i + 1] = g[i]
        B[2, 2 * i], B[2, 2 * i + 1] = g[i, 1], g[i, 0]
    D = E / (1 - nu ** 2) * np.array([[1, nu, 0], [nu, 1, 0], [0, 0, (1 - nu) / 2]])
    return area * t * B.T @ D @ B


def global_stiffness(pos, tri, E, A, t, nu, model) -> np.ndarray:
    n = len(pos)
    K = np.zeros((2 * n, 2 * n))
    for e in tri:
        Ke = element_stiffness(pos[e], E, A, t, nu, model)
        dofs = np.ravel([[2 * v, 2 * v + 1] for v in e])
        K[np.ix_(dofs, dofs)] += Ke
    return K


def element_stress(x, u, E, A, t, nu, model) -> np.ndarray:
    g, area = shape_gradients(x)
    if model == "truss":
        s = np.zeros((2, 2))
        for a, b in ((0, 1), (1, 2), (2, 0)):
            d = x[b] - x[a]
            L = np.linalg.norm(d)
            n = d / L
            N = E * A * n @ (u[b] - u[a]) / L
            s += N * L * np.outer(n, n)
        return s / (area * t)
    grad_u = sum(np.outer(u[i], g[i]) for i in range(3))
    eps = 0.5 * (grad_u + grad_u.T)
    vec = np.array([eps[0, 0], eps[1, 1], 2 * eps[0, 1]])
    D = E / (1 - nu ** 2) * np.array([[1, nu, 0], [nu, 1, 0], [0, 0, (1 - nu) / 2]])
    sx, sy, sxy = D @ vec
    return np.array([[sx, sxy], [sxy, sy]])


def split(sigma):
    w, v = np.linalg.eigh(sigma)
    plus = sum(max(0.0, w[i]) * np.outer(v[:, i], v[:, i]) for i in range(2))
    minus = sum(min(0.0, w[i]) * np.outer(v[:, i], v[:, i]) for i in range(2))
    return plus, minus


def m(a):
    n = np.linalg.norm(a)
    return np.outer(a, a) / n if n > 0 else np.zeros((2, 2))


def analysis(pos, tri, u, E, A, t, nu, model):
    """Everything the kernels compute, as a dict of float64 arrays."""
    nn, mm = len(pos), len(tri)
    out = {k: np.zeros((mm, 2, 2)) for k in ("tri_stress", "tri_stress_tensile", "tri_stress_compressive")}
    fp, fm = np.zeros((nn, 2)), np.zeros((nn, 2))
    per_node_p = [[] for _ in range(nn)]
    per_node_m = [[] for _ in range(nn)]
    for k, e in enumerate(tri):
        s = element_stress(pos[e], u[e], E, A, t, nu, model)
        sp, sm = split(s)
        out["tri_stress"][k], out["tri_stress_tensile"][k], out["tri_stress_compressive"][k] = s, sp, sm
        g, area = shape_gradients(pos[e])
        for i, v in enumerate(e):
            f_p = -area * t * sp @ g[i]
            f_m = -area * t * sm @ g[i]
            fp[v] += f_p
            fm[v] += f_m
            per_node_p[v].append(f_p)
            per_node_m[v].append(f_m)
    zeta = np.zeros((nn, 2, 2))
    value = np.zeros(nn)
    normal = np.zeros((nn, 2))
    for v in range(nn):
        zeta[v] = 0.5 * (-m(fp[v]) + sum(map(m, per_node_p[v])) + m(fm[v]) - sum(map(m, per_node_m[v])))
        w, vec = np.linalg.eigh(zeta[v])
        value[v], normal[v] = w[1], vec[:, 1]
    out.update(node_force_tensile=fp, node_force_compressive=fm, node_separation=zeta,
               node_separation_value=value, node_separation_normal=normal)
    return out


def random_mesh(rng, kind="grid", size=6):
    """A random small mesh with jittered interior nodes (all kinds of warp_paper.mesh)."""
    from warp_paper import mesh

    if kind == "grid":
        base = mesh.grid_mesh(1.0, 0.8, size, size - 1, rng.choice(["one", "alternating"]))
    elif kind == "equilateral":
        base = mesh.equilateral_mesh(1.0, 0.8, 1.0 / size)
    else:
        base = mesh.polygon_mesh([[0, 0], [1, 0], [1.1, 0.9], [0, 0.8]], 1.0 / size,
                                 holes=[[[0.4, 0.3], [0.6, 0.3], [0.5, 0.5]]])
    pos = base.node_position.copy()
    interior = np.setdiff1d(np.arange(len(pos)), base.boundary_nodes())
    pos[interior] += rng.uniform(-0.15, 0.15, (len(interior), 2)) / size
    return mesh.Mesh(pos, base.tri_nodes)
