"""The five per-point functions of the whole-path NLP as CasADi functions (``planning/solvers/path_nlp.py``
assembles them; ``tier_up.py`` compiles them again at -O1): f, g, (f, ∇f), (g, ∂g/∂q) and the upper
triangle of the Hessian of σ f + λᵀ g in the six joint angles of one point."""

from __future__ import annotations

import casadi as ca


def symbolic_blocks(point_nlp: ca.Function, clearance=None) -> dict[str, ca.Function]:
    """The per-point functions as CasADi functions (built from ``point_nlp``'s expressions).

    ``clearance``: a problem's :class:`~nlpplan.cell.sdf.ClearanceRows`, appended to g; their
    Jacobian and Hessian are its written-out ones (no AD through the distance field's calls)."""
    q, p = point_nlp.sx_in()
    f, g = point_nlp(q, p)
    n_g = int(g.numel())
    n_c = 0 if clearance is None else clearance.count
    sigma, lam = ca.SX.sym("sigma"), ca.SX.sym("lam", n_g + n_c)
    hess, _ = ca.hessian(sigma * f + ca.dot(lam[:n_g], g), q)
    jac = ca.jacobian(g, q)
    g_value, g_jac, g_jac_value = g, jac, g
    if n_c:
        r0, _, _ = clearance.expressions(q, 0)
        r1, J1, _ = clearance.expressions(q, 1)
        r2, _, hess_c = clearance.expressions(q, 2)
        g_value, g_jac_value, g_jac = ca.vertcat(g, r0), ca.vertcat(g, r1), ca.vertcat(jac, J1)
        hess = hess + hess_c(lam[n_g:])
    pt_f = ca.Function("pt_f", [q, p], [f], ["q", "p"], ["f"])
    pt_g = ca.Function("pt_g", [q, p], [g_value], ["q", "p"], ["g"])
    functions = [pt_f, pt_g,
                 ca.Function("pt_grad_f", [q, p], [f, ca.gradient(f, q)], ["q", "p"], ["f", "grad"]),
                 ca.Function("pt_jac_g", [q, p], [g_jac_value, g_jac], ["q", "p"], ["g", "jac"]),
                 ca.Function("pt_hess", [q, p, sigma, lam], [ca.triu(hess)], ["q", "p", "sigma", "lam"],
                             ["hess"])]
    return {fn.name(): fn for fn in functions}
