"""The fracture analysis of one solved configuration in two launches (docs/method.md sections 3-6):
one thread per triangle for its stress (section 3), the stress's tensile / compressive split
(section 4) and the inverted-triangle check at x + u, and, in the scatter variant, its corner
forces (section 5) added to the node accumulators; then one thread per node for the separation
tensor and its largest eigenpair (section 6), after walking the node's corners in a fixed order
in the gather variant.

The arithmetic is that of the separate kernels (kernels/fem/stress.py, split.py, forces.py,
separation.py), through the same ``wp.func`` helpers and in the same order, so on the CPU the
fused pass writes the separate kernels' results bit for bit; it saves their launches and the
re-reading of positions, displacements and stresses between them.
"""


import functools

import warp as wp

from .. import parallel
from ..fem.material import material_struct
from ..fem.stress import stress_funcs
from ..types import linalg
from .forces import force_funcs
from .separation import separation_func

__all__ = ["eval_tri_analysis", "gather_node_separation"]


@functools.lru_cache(maxsize=None)
def _kernel(scalar):
    la = linalg(scalar)
    vec2, mat22 = la.vec2, la.mat22
    Params = material_struct(scalar)
    stress, force, separation = stress_funcs(scalar), force_funcs(scalar), separation_func(scalar)

    @wp.func
    def analyse_triangle(t: int, i0: int, i1: int, i2: int, node_position: wp.array(dtype=vec2),
                         node_displacement: wp.array(dtype=vec2), params: Params, tri_stress: wp.array(dtype=mat22),
                         tri_stress_tensile: wp.array(dtype=mat22), tri_stress_compressive: wp.array(dtype=mat22),
                         first: wp.array(dtype=wp.int32)):
        # stress, split and inversion check of triangle t; returns what its corner forces need
        x0 = node_position[i0]
        x1 = node_position[i1]
        x2 = node_position[i2]
        u0 = node_displacement[i0]
        u1 = node_displacement[i1]
        u2 = node_displacement[i2]
        g0, g1, g2, area = la.shape_gradients(x0, x1, x2)
        sigma = stress.element_stress(x0, x1, x2, u0, u1, u2, g0, g1, g2, area, params)
        plus, minus = la.split_sym2(sigma)
        tri_stress[t] = sigma
        tri_stress_tensile[t] = plus
        tri_stress_compressive[t] = minus
        if stress.inverted(x0 + u0, x1 + u1, x2 + u2):
            wp.atomic_min(first, 0, t)
        return g0, g1, g2, area, plus, minus

    @wp.kernel(module="unique")
    def tri_analysis_kernel(node_position: wp.array(dtype=vec2), tri_nodes: wp.array2d(dtype=wp.int32),
                            node_displacement: wp.array(dtype=vec2), params: Params,
                            tri_stress: wp.array(dtype=mat22), tri_stress_tensile: wp.array(dtype=mat22),
                            tri_stress_compressive: wp.array(dtype=mat22), first: wp.array(dtype=wp.int32),
                            start: int):
        t = wp.tid() + start
        analyse_triangle(t, tri_nodes[t, 0], tri_nodes[t, 1], tri_nodes[t, 2], node_position, node_displacement,
                         params, tri_stress, tri_stress_tensile, tri_stress_compressive, first)

    @wp.kernel(module="unique")
    def tri_analysis_scatter_kernel(node_position: wp.array(dtype=vec2), tri_nodes: wp.array2d(dtype=wp.int32),
                                    node_displacement: wp.array(dtype=vec2), params: Params,
                                    tri_stress: wp.array(dtype=mat22), tri_stress_tensile: wp.array(dtype=mat22),
                                    tri_stress_compressive: wp.array(dtype=mat22), first: wp.array(dtype=wp.int32),
                                    node_force_tensile: wp.array(dtype=vec2),
                                    node_force_compressive: wp.array(dtype=vec2),
                                    node_tensile_outer: wp.array(dtype=mat22),
                                    node_compressive_outer: wp.array(dtype=mat22), start: int):
        t = wp.tid() + start
        i0 = tri_nodes[t, 0]
        i1 = tri_nodes[t, 1]
        i2 = tri_nodes[t, 2]
        g0, g1, g2, area, plus, minus = analyse_triangle(t, i0, i1, i2, node_position, node_displacement, params,
                                                         tri_stress, tri_stress_tensile, tri_stress_compressive,
                                                         first)
        force.scatter_tri_forces(i0, i1, i2, g0, g1, g2, area, params, plus, minus, node_force_tensile,
                                 node_force_compressive, node_tensile_outer, node_compressive_outer)

    @wp.kernel(module="unique")
    def node_gather_separation_kernel(node_position: wp.array(dtype=vec2), tri_nodes: wp.array2d(dtype=wp.int32),
                                      params: Params, tri_stress_tensile: wp.array(dtype=mat22),
                                      tri_stress_compressive: wp.array(dtype=mat22),
                                      node_corner_count: wp.array(dtype=wp.int32),
                                      node_corners: wp.array2d(dtype=wp.int32),
                                      node_force_tensile: wp.array(dtype=vec2),
                                      node_force_compressive: wp.array(dtype=vec2),
                                      node_separation: wp.array(dtype=mat22),
                                      node_separation_value: wp.array(dtype=scalar),
                                      node_separation_normal: wp.array(dtype=vec2), start: int):
        i = wp.tid() + start
        fp, fm, op, om = force.gather_node_forces(i, node_position, tri_nodes, params, tri_stress_tensile,
                                                  tri_stress_compressive, node_corner_count, node_corners)
        zeta, value, normal = separation(fp, fm, op, om)
        node_force_tensile[i] = fp
        node_force_compressive[i] = fm
        node_separation[i] = zeta
        node_separation_value[i] = value
        node_separation_normal[i] = normal

    return tri_analysis_kernel, tri_analysis_scatter_kernel, node_gather_separation_kernel


def eval_tri_analysis(node_position: wp.array, tri_nodes: wp.array, node_displacement: wp.array, params,
                      tri_stress: wp.array, tri_stress_tensile: wp.array, tri_stress_compressive: wp.array,
                      first: wp.array, node_sums: tuple | None = None, scratch: tuple | None = None) -> None:
    """One launch over the (M,) triangles: tri_stress and its tensile / compressive parts, (M,) mat22
    [Pa], written; first[0] lowered to the lowest triangle inverted at x + u (as
    stress.first_inverted_triangle: set it to M beforehand).

    node_sums: None, or the four (N,) accumulators (f+, f- vec2 [N]; sum m(f+), sum m(f-) mat22 [N])
    of forces.accumulate_node_forces, zeroed beforehand, into which every triangle's corner forces
    are added (the scatter variant; then separation.eval_node_separation finishes the analysis).

    On the CPU from kernels.parallel.SPLIT_FROM triangles the triangles are cut into ranges run on
    host threads at once (a CPU atomic is no atomic across threads): each range after the first
    lowers a first[0] of its own and adds into accumulators of its own, its N rows of each of
    ``scratch`` (a first array of at least ranges - 1 entries, then four arrays like node_sums of at
    least (ranges - 1) N; made when None), which are added to node_sums in range order after (the
    stresses are the same bits as one launch's, the sums' bits depend on the size alone)."""
    kernels = _kernel(tri_stress.dtype._wp_scalar_type_)
    device, m = tri_stress.device, tri_nodes.shape[0]
    parts = parallel.ranges(device, m)
    kernel = kernels[0] if node_sums is None else kernels[1]
    extra = len(parts) - 1
    if not extra:
        firsts, sums = [first], [node_sums]
    else:
        n = node_position.shape[0]
        if scratch is None:
            sums_scratch = () if node_sums is None else tuple(wp.empty(extra * n, dtype=a.dtype, device=device)
                                                              for a in node_sums)
            scratch = (wp.empty(extra, dtype=wp.int32, device=device),) + sums_scratch
        firsts = [first] + [scratch[0][k:k + 1] for k in range(extra)]
        scratch[0][:extra].fill_(m)
        sums = [node_sums]
        if node_sums is not None:
            for a in scratch[1:]:
                a[:extra * n].zero_()
            sums += [tuple(a[k * n:(k + 1) * n] for a in scratch[1:]) for k in range(extra)]

    def inputs(k, start, count):
        own = [node_position, tri_nodes, node_displacement, params, tri_stress, tri_stress_tensile,
               tri_stress_compressive, firsts[k]]
        return own + ([] if node_sums is None else list(sums[k])) + [start]

    parallel.launch(kernel, device, parts, inputs)
    if extra:  # on the CPU: views of the device arrays
        lowest = first.numpy()
        lowest[0] = min(int(lowest[0]), *(int(f.numpy()[0]) for f in firsts[1:]))
        if node_sums is not None:
            for k in range(1, len(parts)):
                for total, part in zip(node_sums, sums[k]):
                    host = total.numpy()
                    host += part.numpy()


def gather_node_separation(node_position: wp.array, tri_nodes: wp.array, params, tri_stress_tensile: wp.array,
                           tri_stress_compressive: wp.array, node_corner_count: wp.array, node_corners: wp.array,
                           node_force_tensile: wp.array, node_force_compressive: wp.array,
                           node_separation: wp.array, node_separation_value: wp.array,
                           node_separation_normal: wp.array) -> None:
    """One launch over the (N,) nodes: f+ and f- [N] summed over each node's corners in the fixed
    order of forces.gather_node_forces (the same corner table), then the separation tensor, its
    largest eigenvalue and unit eigenvector as separation.eval_node_separation (the gather variant).
    On the CPU the nodes are cut into ranges run at once (kernels.parallel): the same bits."""
    kernel = _kernel(node_separation_value.dtype)[2]
    device = node_separation.device
    parallel.launch(kernel, device, parallel.ranges(device, node_separation.shape[0]),
                    lambda k, start, count: [node_position, tri_nodes, params, tri_stress_tensile,
                                             tri_stress_compressive, node_corner_count, node_corners,
                                             node_force_tensile, node_force_compressive, node_separation,
                                             node_separation_value, node_separation_normal, start])
