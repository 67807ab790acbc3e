"""Gradient descent ``sigma <- sigma - eta grad J`` (eq. 3.45) with the thesis' step-size
rules (section 3.6) and its point-to-point variant (section 5.2), plus an Armijo
backtracking line search that needs no step size at all.

Every rule descends ``J`` plus the mission-boundary penalty and projects onto the family
bounds; the result is the best iterate that stays inside the mission.
"""

from __future__ import annotations

import numpy as np

from ..costs import Objective, ObstacleAvoidance
from ..errors import DegenerateTrajectoryError
from .base import Context, LocalResult, finish, register


def _per_target_gradients(ctx: Context, ev) -> np.ndarray:
    """``grad J_m`` for every target (internal coordinates), shape ``(M, P)``."""
    return ctx.problem.per_target_gradients(ev.motions)


def _penalty_gradient(ctx: Context, obj: Objective, ev) -> np.ndarray:
    """The gradient of the objective's penalty terms alone (all but the cost)."""
    G = np.zeros_like(ev.positions)
    for w, term in obj.terms[1:]:
        G += w * term.evaluate(ctx.problem, ev.positions, True)[1]
    return ctx.problem.pullback(ev.motions, G)


#: the step-size rules' options: the step ``eta`` (default: 0.15 in parameter units for the
#: normalized rules, else the step that moves the parameters by 0.1 at the start) and the
#: stopping gradient norm ``epsilon`` (default: 1e-6 times the start's)
STEP_RULE = {"eta": None, "epsilon": None}


def _descend(ctx: Context, z0: np.ndarray, rule: str) -> LocalResult:
    opts = ctx.settings(STEP_RULE)
    obj = ctx.objective(z_scale=z0)
    trace = ctx.trace()
    z = ctx.project(np.asarray(z0, dtype=float))
    ev = obj.evaluate(z)
    g = ev.gradient
    g0 = float(np.linalg.norm(g))
    eps = opts["epsilon"]
    eps = float(1e-6 * max(g0, 1e-300) if eps is None else eps)
    eta = opts["eta"]
    if eta is None:
        # the normalized rules take eta in parameter units (thesis: 0.1 to 0.2); the raw
        # rules scale it so the first step moves the parameters by 0.1
        normalized = rule in ("normalized", "per-target", "point-to-point")
        eta = 0.15 if normalized else 0.1 / max(g0, 1e-300)
    eta = float(eta)
    trace.record(z, ctx.true_cost(ev), g0, 0.0, ev.positions, rule, ev.value, start=True)
    M = len(ctx.problem.targets)
    message = f"reached {ctx.iterations} iterations"
    ended_normally = True
    for it in range(ctx.iterations):
        gnorm = float(np.linalg.norm(g))
        if gnorm < eps:
            message = f"gradient norm {gnorm:.3g} < epsilon {eps:.3g}"
            break
        if rule == "fixed":
            d = eta * g
        elif rule == "decay":
            d = eta * 0.1**it * g
        elif rule == "normalized":
            d = eta * g / gnorm
        elif rule in ("per-target", "point-to-point"):
            gm = _per_target_gradients(ctx, ev)
            norms = np.linalg.norm(gm, axis=1)
            gb = _penalty_gradient(ctx, obj, ev)
            if rule == "per-target":
                # eq. 3.57, grad J = sum_m eta_m grad J_m, with eta_m = eta / (M |grad J_m|):
                # every target pulls with the same strength
                live = norms > 0
                d = (eta / M) * np.sum(gm[live] / norms[live, None], axis=0)
            else:
                # section 5.2: one target's gradient per update, cycling through the targets
                m = it % M
                d = eta * gm[m] / norms[m] if norms[m] > 0 else np.zeros_like(g)
            d = d + eta * gb / max(np.linalg.norm(gb), 1.0)
        else:  # pragma: no cover - guarded by the registry
            raise ValueError(rule)
        z_new = ctx.project(z - d)
        try:
            ev = obj.evaluate(z_new)
        except DegenerateTrajectoryError as exc:
            message = f"stopped: {exc}"
            ended_normally = False
            break
        step = float(np.linalg.norm(z_new - z))
        z, g = z_new, ev.gradient
        trace.record(z, ctx.true_cost(ev), float(np.linalg.norm(g)), step, ev.positions, rule,
                     ev.value)
    return finish(ctx, trace, z, obj.evaluations, message, label=rule,
                  ended_normally=ended_normally)


@register("gd-fixed", "thesis: gradient descent with a fixed step eta (eq. 3.45)",
          options=STEP_RULE)
def gd_fixed(ctx: Context, z0: np.ndarray) -> LocalResult:
    return _descend(ctx, z0, "fixed")


@register("gd-decay", "thesis: eta multiplied by 0.1 after every iteration (section 3.6)",
          options=STEP_RULE)
def gd_decay(ctx: Context, z0: np.ndarray) -> LocalResult:
    return _descend(ctx, z0, "decay")


@register("gd-normalized", "thesis: normalized gradient, eta in [0.1, 0.2] (section 3.6)",
          options=STEP_RULE)
def gd_normalized(ctx: Context, z0: np.ndarray) -> LocalResult:
    return _descend(ctx, z0, "normalized")


@register("gd-per-target", "thesis: one eta_m per target, grad J = sum eta_m grad J_m (eq. 3.57)",
          options=STEP_RULE)
def gd_per_target(ctx: Context, z0: np.ndarray) -> LocalResult:
    return _descend(ctx, z0, "per-target")


@register("point-to-point", "thesis: one target's gradient per update, cycling (section 5.2)",
          options=STEP_RULE)
def point_to_point(ctx: Context, z0: np.ndarray) -> LocalResult:
    return _descend(ctx, z0, "point-to-point")


#: Armijo's options: the first trial step in parameter units, and the sensing-radius scale
ARMIJO = {"initial_step": 0.1, "radius_scale": 1.0}


@register("armijo", "steepest descent with a backtracking (Armijo) line search, no step size",
          options=ARMIJO)
def armijo(ctx: Context, z0: np.ndarray) -> LocalResult:
    opts = ctx.settings(ARMIJO)
    radius_scale = float(opts["radius_scale"])
    obj = ctx.objective(radius_scale=radius_scale, z_scale=z0)
    trace = ctx.trace()
    z = ctx.project(np.asarray(z0, dtype=float))
    ev = obj.evaluate(z)
    f, g = ev.value, ev.gradient
    def true_J(e):
        return ctx.true_cost(e, radius_scale)

    trace.record(z, true_J(ev), np.linalg.norm(g), 0.0, ev.positions, "armijo", ev.value,
                 start=True)
    s = float(opts["initial_step"])  # step length in parameter units
    c1 = 1e-4
    message = f"reached {ctx.iterations} iterations"
    ended_normally = True
    for _ in range(ctx.iterations):
        gnorm = float(np.linalg.norm(g))
        if gnorm == 0.0:
            message = "zero gradient"
            break
        accepted = False
        for _bt in range(40):
            z_new = ctx.project(z - s * g / gnorm)
            dz = z_new - z
            try:
                ev_new = obj.evaluate(z_new)
            except DegenerateTrajectoryError:
                s *= 0.5
                continue
            if ev_new.value <= f + c1 * float(g @ dz):
                accepted = True
                break
            s *= 0.5
        if not accepted or np.linalg.norm(dz) == 0.0:
            # as scipy's ABNORMAL_TERMINATION_IN_LNSRCH: not a success
            message = "line search found no decrease (a local minimum or a kink)"
            ended_normally = False
            break
        step = float(np.linalg.norm(dz))
        z, ev, f, g = z_new, ev_new, ev_new.value, ev_new.gradient
        trace.record(z, true_J(ev), np.linalg.norm(g), step, ev.positions, "armijo", ev.value)
        s *= 2.0
    return finish(ctx, trace, z, obj.evaluations, message, label="armijo",
                  ended_normally=ended_normally)


GD_OBSTACLE = {"eta1": None, "eta2": None, "eta3": 0.5}


@register("gd-obstacle", "thesis: sigma -= eta3 eta1 grad J1 + (1 - eta3) eta2 grad J2, J2 the "
                         "obstacle term (eq. 3.53-3.56)", options=GD_OBSTACLE)
def gd_obstacle(ctx: Context, z0: np.ndarray) -> LocalResult:
    """The thesis' combined update with the coverage cost J1 (and the feasibility penalties)
    and the obstacle term J2. Unless given, eta1 and eta2 normalize their gradients (steps of
    0.15 in parameter units) and eta3 = 0.5."""
    opts = ctx.settings(GD_OBSTACLE)
    obj1 = ctx.objective(z_scale=z0)
    obj2 = Objective(ctx.problem, [(1.0, ObstacleAvoidance())], reuse=True)
    eta3 = float(opts["eta3"])
    trace = ctx.trace()
    z = ctx.project(np.asarray(z0, dtype=float))
    ev1 = obj1.evaluate(z)
    trace.record(z, ctx.true_cost(ev1), np.linalg.norm(ev1.gradient), 0.0, ev1.positions,
                 "gd-obstacle", ev1.value, start=True)
    message = f"reached {ctx.iterations} iterations"
    ended_normally = True
    for _ in range(ctx.iterations):
        g1 = ev1.gradient
        g2 = obj2.evaluate(z).gradient
        n1, n2 = float(np.linalg.norm(g1)), float(np.linalg.norm(g2))
        eta1 = float(opts["eta1"] if opts["eta1"] is not None else 0.15 / n1 if n1 > 0 else 0.0)
        eta2 = float(opts["eta2"] if opts["eta2"] is not None else 0.15 / n2 if n2 > 0 else 0.0)
        z_new = ctx.project(z - eta3 * eta1 * g1 - (1.0 - eta3) * eta2 * g2)
        try:
            ev1 = obj1.evaluate(z_new)
        except DegenerateTrajectoryError as exc:
            message = f"stopped: {exc}"
            ended_normally = False
            break
        step = float(np.linalg.norm(z_new - z))
        z = z_new
        trace.record(z, ctx.true_cost(ev1), np.linalg.norm(ev1.gradient), step, ev1.positions,
                     "gd-obstacle", ev1.value)
    return finish(ctx, trace, z, obj1.evaluations + obj2.evaluations, message,
                  label="gd-obstacle", ended_normally=ended_normally)
