"""Uncertainty dynamics, the cost J and its exact gradient in the agents' positions.

Discrete time (docs/model.md#discrete-time), with ``P_{m,k} = 1 - prod_n (1 - p_n)`` the
joint detection at ``t_k`` of the agents' detection models (:mod:`persistmon.sensing`; the compiled
:func:`~persistmon.sensing.miss_slope` gives each ``1 - p_n`` and ``dp_n/dD``):

* Lindley recursion with the trapezoid rule in P,
  ``Q_{m,k+1} = max(0, Q_{m,k} + dt (A_m - B (P_{m,k} + P_{m,k+1}) / 2))`` (eq. 3.9: Q never
  goes negative and stays at 0 while ``A_m <= B P_m``); second order in dt, and the scheme of
  the independent values of docs/model.md#reference-values;
* trapezoid rule ``J = dt sum_m (Q_{m,0}/2 + Q_{m,1} + ... + Q_{m,K-1} + Q_{m,K}/2)`` (eq. 3.10).

The gradient is the IPA of docs/model.md#reverse-pass: ``grad Q`` resets to 0 where the
max clips (eq. 3.40-3.41), so ``dJ/dQ_{m,k} = lam_{m,k}`` obeys
``lam_{m,k} = dt w_k + lam_{m,k+1} [not clipped at k+1]``, and ``P_{m,k}`` enters the steps
into ``k`` and ``k+1``: ``dJ/dP_{m,k} = -B dt/2 (mu_{m,k} + mu_{m,k+1})`` with
``mu_{m,j} = lam_{m,j} [not clipped at j]`` (0 outside ``1..K``). The loop only needs the
(target, agent) pairs within sensing range, which the forward pass records, and the clips, as
runs of consecutive steps (:func:`~persistmon.kernels.reference.close_runs`): between two
clips ``mu`` has a closed form (a sum of ``dt w_k``), so the reverse pass costs
O(records + runs + K), not O(K M). The pairs do not depend on Q: on two threads, one finds them
while the other steps Q, and the reverse pass shares its steps out (:mod:`persistmon.parallel`;
the same numbers). The result is ``dJ/ds`` for every agent and step, which
:mod:`persistmon.motion` pulls back to the trajectory parameters: ``grad J = sum_k dJ/ds_k .
ds_k/dz`` (eq. 3.44 in discrete form).

Targets are ``(M, 2)`` (static) or ``(K+1, M, 2)`` (moving: ``w_m(t_k)`` at every step). The
kernels see both as ``(S, M, 2)`` and read step ``k``'s row ``k * stride`` (stride 0 or 1), so
static targets cost nothing extra. Target paths do not depend on the agents' parameters, so
``dJ/ds`` keeps its form with ``w_m`` replaced by ``w_m(t_k)``, and stays exact.

Static targets (from ``_GRID_MIN_TARGETS`` of them on) go through
:func:`~persistmon.kernels.grid.grid_pass`, which culls the pairs with a grid of cells wider
than every agent's detection support and steps Q
only where a target is detected (in closed form in between); it finds the same pairs and
clips as the plain loop that moving targets keep (in another order within a step), and J, Q
and the records to rounding.
"""

from __future__ import annotations

import numpy as np

from . import parallel, workspace
from .kernels import Records
from .kernels.grid import Mode, grid_pass
from .kernels.reference import forward, simulate
from .kernels.reverse import reverse
from .polygons import as_shapes
from .sensing import (
    general,
    pack,
    travel_headings,
    travel_headings_vjp,
    uses_heading,
)


def _sight(obs):
    """The obstacles the kernels test line of sight against (a
    :class:`~persistmon.polygons.Shapes` pack), or None. The kernels are compiled separately
    for None (``if obs is not None`` is pruned at compile time): without visibility code the
    hot loop stays as tight as a plain cost loop (3x faster)."""
    return obs if obs.count else None


# -- spatial culling for static targets -----------------------------------------------------
# Detection has compact support (p = 0 beyond the model's support, sensing.pack's reach), so
# with static targets binned once into a uniform grid of cells wider than every support plus
# a skin, the targets within reach + skin of an agent are in the 3 x 3 cells around its own
# (a target two cells away is more than a cell width away). Each agent keeps those as a
# neighbour list (a Verlet list) until it has moved a skin away, so the kernels test a few
# targets per agent and step instead of all M, and find exactly the pairs the plain loop
# finds; each target's miss product is formed in agent order n = 0..N-1 as in the plain loop.

#: use the grid for static targets from this many targets on (tests set 0 or a huge value)
_GRID_MIN_TARGETS = 8
_GRID_MARGIN = 1.01  # cell width / (largest support + skin): room for the cell index' rounding
#: the neighbour lists' skin, in units of the largest support: lists hold the targets within
#: reach + skin and last until the agent has moved that far (at speed 1, dt 0.01 and r 1: 25 steps)
_SKIN = 0.25


_grid_cache: dict[tuple, tuple | None] = {}


def _grid(tgt, stride, reach):
    """:func:`_make_grid`, remembered for the last few target sets (a problem's targets and
    supports are the same from call to call)."""
    if stride != 0 or tgt.shape[1] < max(1, _GRID_MIN_TARGETS):  # moving or few targets
        return None
    key = (tgt.tobytes(), tgt.shape, reach.tobytes(), _GRID_MIN_TARGETS, _SKIN, _GRID_MARGIN)
    grid = _grid_cache.get(key, False)
    if grid is False:
        if len(_grid_cache) >= 8:
            _grid_cache.clear()
        grid = _grid_cache[key] = _make_grid(tgt, stride, reach)
    return grid


def _make_grid(tgt, stride, reach):
    """``(order, cell_start, params)`` binning static targets, or None (moving targets, few
    targets, or supports the grid cannot use: an unbounded one, say).
    ``params = (x0, y0, 1/width, nx, ny, skin)``; the targets of cell ``c = iy * nx + ix``
    are ``order[cell_start[c]:cell_start[c + 1]]``, ascending."""
    M = tgt.shape[1]
    if stride != 0 or M < max(1, _GRID_MIN_TARGETS) or reach.size == 0:
        return None
    rmax = float(np.abs(reach).max())  # inf (unbounded): no grid
    xy = tgt[0]
    if not (np.isfinite(rmax) and rmax > 0.0 and np.all(np.isfinite(xy))):
        return None
    lo = xy.min(axis=0)
    span = xy.max(axis=0) - lo
    skin = _SKIN * rmax
    width = _GRID_MARGIN * (rmax + skin)
    max_cells = max(64, 4 * M)
    while (np.floor(span[0] / width) + 1) * (np.floor(span[1] / width) + 1) > max_cells:
        width *= 2.0
    inv = 1.0 / width
    nx = int(np.floor(span[0] * inv)) + 1
    ny = int(np.floor(span[1] * inv)) + 1
    ix = np.clip(np.floor((xy[:, 0] - lo[0]) * inv).astype(np.int64), 0, nx - 1)
    iy = np.clip(np.floor((xy[:, 1] - lo[1]) * inv).astype(np.int64), 0, ny - 1)
    cell = iy * nx + ix
    order = np.argsort(cell, kind="stable").astype(np.int64)
    cell_start = np.zeros(nx * ny + 1, dtype=np.int64)
    np.cumsum(np.bincount(cell, minlength=nx * ny), out=cell_start[1:])
    return order, cell_start, np.array([lo[0], lo[1], inv, nx, ny, skin], dtype=np.float64)


def _targets(targets, n_points):
    """Targets as ``(S, M, 2)`` and the row stride per step: ``(M, 2)`` static targets as one
    row read at every step (stride 0), ``(K+1, M, 2)`` moving ones row by row (stride 1)."""
    tgt = np.asarray(targets, dtype=np.float64)
    if tgt.ndim == 3:
        if tgt.shape[0] != n_points or tgt.shape[2] != 2:
            raise ValueError(f"moving targets must have shape (K+1, M, 2) = ({n_points}, M, 2)"
                             f" (got {tgt.shape})")
        return np.ascontiguousarray(tgt), 1
    return np.ascontiguousarray(np.reshape(tgt, (1, -1, 2))), 0


def _prepare(positions, targets, growth, q0, radius, obstacles, models):
    """The kernels' arguments; ``sen`` is :func:`persistmon.sensing.pack`'s
    ``(sensors, reach)`` of the team's models and radii."""
    obs = as_shapes(np.zeros((0, 3)) if obstacles is None else obstacles)
    pos = np.ascontiguousarray(positions, dtype=np.float64)
    return (pos, _targets(targets, pos.shape[1]),
            np.ascontiguousarray(growth, dtype=np.float64),
            np.ascontiguousarray(q0, dtype=np.float64),
            pack(models, radius), obs)


def _headings(pos, models, headings):
    """The kernels' ``heading`` and whether they record ``dP/dh``: None (the fast path, its
    code compiled without the general one) where every model is of
    :data:`~persistmon.sensing.FAST_KINDS`; else the agents' unit headings ``(N, K+1, 2)``,
    ``headings`` if given, else the paths' direction of travel
    (:func:`~persistmon.sensing.travel_headings`), read only where a model needs one (zeros
    where none does). Returns it, whether some model needs it, and whether it is the
    direction of travel."""
    N = pos.shape[0]
    if not general(models, N):
        return None, False, False
    if not uses_heading(models, N):
        return _zero_headings(pos.shape), False, False
    if headings is None:
        return np.ascontiguousarray(travel_headings(pos)), True, True
    head = np.ascontiguousarray(headings, dtype=np.float64)
    if head.shape != pos.shape:
        raise ValueError(f"headings must have the positions' shape {pos.shape} (got "
                         f"{head.shape})")
    return head, True, False


_zero_cache: dict[tuple, np.ndarray] = {}


def _zero_headings(shape):
    """Read-only zeros of ``shape`` (the general path's headings that no model reads)."""
    z = _zero_cache.get(shape)
    if z is None:
        if len(_zero_cache) >= 8:
            _zero_cache.clear()
        z = _zero_cache[shape] = np.zeros(shape)
        z.flags.writeable = False
    return z


def _lazy_ok(growth, reduction, q0, dt):
    """Whether :func:`~persistmon.kernels.grid.grid_pass` applies: undetected targets grow
    (``dt A_m > 0``) from ``Q_0 >= 0``, so they never clip, and B is finite (true of every valid
    scenario)."""
    return bool(np.isfinite(reduction) and np.all(dt * growth > 0.0) and np.all(q0 >= 0.0))


#: step every target at every step (dense) up to this many targets, else only the detected
#: ones (on bench/cost_gradient.py's two cases, dense is 1.3x faster for J at 25 targets and
#: 1.3x slower at 100)
_DENSE_MAX_TARGETS = 48


def _dense(q0) -> bool:
    return q0.shape[0] <= _DENSE_MAX_TARGETS


def _grid_for(tgt, growth, reduction, q0, sen, dt):
    """The grid of :func:`_grid`, or None where :func:`~persistmon.kernels.grid.grid_pass`
    does not apply."""
    return _grid(*tgt, sen[1]) if _lazy_ok(growth, reduction, q0, dt) else None


#: empty records (:func:`_run_simulate` makes none)
_NO_RECORDS = Records(np.empty(0, dtype=np.int32), np.empty(0, dtype=np.int32), np.empty((0, 2)),
                      None, np.empty(0, dtype=np.int64), np.empty((0, 3), dtype=np.int64),
                      np.empty(0, dtype=np.int64))


def _run_simulate(pos, tgt, growth, reduction, q0, sen, dt, history, obs, head=None):
    grid = _grid_for(tgt, growth, reduction, q0, sen, dt)
    if grid is None:
        return simulate(pos, *tgt, growth, reduction, q0, sen[0], dt, history, _sight(obs),
                         head)
    res = grid_pass(pos, tgt[0], growth, reduction, q0, sen[0], dt, grid, _sight(obs), head,
                    Mode(False, False, history, _dense(q0)), _NO_RECORDS)
    J, Q = res.J, res.Q
    return J, Q


def cost_from_positions(positions, targets, growth_rate, reduction_rate, initial, radius,
                        time_step, obstacles=None, sensing=None, headings=None):
    """J for agent ``positions`` ``(N, K+1, 2)`` at ``t_k = k dt`` and ``targets`` ``(M, 2)``
    or, moving, ``(K+1, M, 2)``; ``obstacles`` block the line of sight, disc rows ``(O, 3)``
    or a :class:`~persistmon.polygons.Shapes` pack of discs and polygons (None:
    sensing sees through everything); ``sensing`` the agents' detection models (a
    :class:`~persistmon.sensing.SensingModel`, one per agent, or None: the thesis' linear
    model), each with its agent's ``radius``; ``headings`` ``(N, K+1, 2)`` the agents' unit
    headings for models that need one (a camera; None: the paths' direction of travel)."""
    pos, tgt, growth, q0, sen, obs = _prepare(positions, targets, growth_rate, initial, radius,
                                              obstacles, sensing)
    head, _, _ = _headings(pos, sensing, headings)
    J, _ = _run_simulate(pos, tgt, growth, float(reduction_rate), q0, sen, float(time_step),
                         False, obs, head)
    return float(J)


def uncertainty_history(positions, targets, growth_rate, reduction_rate, initial, radius,
                        time_step, obstacles=None, sensing=None, headings=None):
    """Q of every target at every step, shape ``(K+1, M)``."""
    pos, tgt, growth, q0, sen, obs = _prepare(positions, targets, growth_rate, initial, radius,
                                              obstacles, sensing)
    head, _, _ = _headings(pos, sensing, headings)
    _, Q = _run_simulate(pos, tgt, growth, float(reduction_rate), q0, sen, float(time_step),
                         True, obs, head)
    return Q


#: pair- and run-buffer sizes seen before, by (agents, steps, targets): spares a retry
_capacity_hint: dict[tuple[int, int, int], tuple[int, int]] = {}


def _forward_records(pos, tgt, growth, reduction, q0, sen, dt, obs, head=None,
                     want_h=False):
    """J and the records of the forward pass, in this thread's workspace (valid until its
    next call): the records are large and only live through one gradient.

    On two threads or more, static targets' pairs are found on one
    (:func:`~persistmon.kernels.grid.grid_pass` with ``pairs`` alone) while Q steps and clips
    on the other; the records are the same.
    With ``head`` (the general path) and ``want_h`` (a model with heading), the records also
    hold ``dP/dh`` (``ph``)."""
    n_agents, n_points, _ = pos.shape
    key = (n_agents, n_points, tgt[0].shape[1])
    hint = _capacity_hint.get(key, (0, 0))
    cap = max(2 * n_agents * n_points, hint[0])
    run_cap = max(1024, hint[1])
    grid = _grid_for(tgt, growth, reduction, q0, sen, dt)
    sensors = sen[0]
    work = workspace.local().part("uncertainty")
    start = work.take("start", n_points + 1, np.int64)
    split = grid is not None and parallel.threads() > 1
    sight = _sight(obs)
    while True:
        rec = Records(work.take("pm", cap, np.int32), work.take("pn", cap, np.int32),
                      work.take("pg", (cap, 2)), work.take("ph", (cap, 2)) if want_h else None,
                      start, work.take("runs", (run_cap, 3), np.int64),
                      work.take("head", tgt[0].shape[1], np.int64))
        if grid is None:
            J, count, n_run, _ = forward(pos, *tgt, growth, reduction, q0, sensors, dt, sight,
                                         head, rec)
        elif split:
            args = (pos, tgt[0], growth, reduction, q0, sensors, dt, grid, sight, head)
            dense = _dense(q0)
            modes = (Mode(False, True, False, dense), Mode(True, False, False, dense))  # Q, pairs
            steps, found = parallel.run_each(grid_pass, [(*args, mode, rec) for mode in modes])
            J, n_run, count = steps.J, steps.n_run, found.count
        else:
            J, count, n_run, _ = grid_pass(pos, tgt[0], growth, reduction, q0, sensors, dt, grid,
                                           sight, head, Mode(True, True, False, _dense(q0)), rec)
        if count <= cap and n_run <= run_cap:
            break
        cap = max(cap, int(count * 1.25))
        run_cap = max(run_cap, int(n_run * 1.25))
    hint = _capacity_hint.get(key, (0, 0))
    _capacity_hint[key] = (max(hint[0], int(count * 1.25)), max(hint[1], int(n_run * 1.25)))
    return J, rec


def _gradient(pos, reduction, dt, rec, weights, grad, grad_h=None):
    """:func:`~persistmon.kernels.reverse.reverse` over all steps, the steps shared out over
    two threads if there are (the same numbers); ``dJ/dh`` into ``grad_h`` where the records have
    heading terms."""
    n_points = pos.shape[1]
    args = (rec, reduction, dt, weights, grad, grad_h if rec.ph is not None else None)
    if parallel.threads() > 1 and n_points >= 1024:
        mid = n_points // 2
        parallel.run_each(reverse, [(*args, mid, n_points), (*args, 0, mid)])
    else:
        reverse(*args, 0, n_points)
    return grad


def cost_and_gradients(positions, targets, growth_rate, reduction_rate, initial, radius,
                       time_step, obstacles=None, work=None, sensing=None, headings=None):
    """J, ``dJ/ds`` ``(N, K+1, 2)`` and ``dJ/dh``, the derivative in the agents' headings
    ``(N, K+1, 2)`` (None where no model needs a heading), at the given ``headings`` held
    fixed (``work``'s arrays if a :class:`~persistmon.workspace.Workspace` is given). The
    caller pulls ``dJ/dh`` back through what the headings depend on (a curve's tangent:
    :meth:`persistmon.motion.Motion.sensitivity_pullback`). Without ``headings`` the headings
    are the paths' direction of travel, and ``dJ/ds`` includes their share (``dJ/dh`` is then
    None): the derivative of J as a function of the positions alone."""
    pos, tgt, growth, q0, sen, obs = _prepare(positions, targets, growth_rate, initial, radius,
                                              obstacles, sensing)
    head, want_h, travel = _headings(pos, sensing, headings)
    J, rec = _forward_records(pos, tgt, growth, float(reduction_rate), q0, sen, float(time_step),
                              obs, head, want_h)
    GH = workspace.take(work, "GH", pos.shape) if want_h else None
    G = _gradient(pos, float(reduction_rate), float(time_step), rec, np.ones(tgt[0].shape[1]),
                  workspace.take(work, "G", pos.shape), GH)
    if travel:
        G += travel_headings_vjp(pos, GH)
        GH = None
    return float(J), G, GH


def cost_and_position_gradient(positions, targets, growth_rate, reduction_rate, initial, radius,
                               time_step, obstacles=None, work=None, sensing=None):
    """J and ``dJ/ds`` of shape ``(N, K+1, 2)`` (``work``'s if a
    :class:`~persistmon.workspace.Workspace` is given): J as a function of the positions
    alone (a model with heading sees the paths' direction of travel, whose share the
    gradient includes; :func:`cost_and_gradients` for given headings)."""
    J, G, _ = cost_and_gradients(positions, targets, growth_rate, reduction_rate, initial,
                                 radius, time_step, obstacles, work, sensing)
    return J, G


def per_target_gradients(positions, targets, growth_rate, reduction_rate, initial, radius,
                         time_step, obstacles=None, sensing=None, headings=None):
    """``(dJ_m/ds, dJ_m/dh)`` for every target m (``J_m = int Q_m dt``), as
    :func:`cost_and_gradients` gives them (``dJ_m/dh`` None without heading models, or
    without ``headings``: then folded into ``dJ_m/ds``); one forward pass and one reverse
    pass per target (thesis eq. 3.57, sec. 5.2)."""
    pos, tgt, growth, q0, sen, obs = _prepare(positions, targets, growth_rate, initial, radius,
                                              obstacles, sensing)
    head, want_h, travel = _headings(pos, sensing, headings)
    _, rec = _forward_records(pos, tgt, growth, float(reduction_rate), q0, sen, float(time_step),
                              obs, head, want_h)
    M = tgt[0].shape[1]
    out = []
    for m in range(M):
        onehot = np.zeros(M)
        onehot[m] = 1.0
        GH = np.empty(pos.shape) if want_h else None
        G = _gradient(pos, float(reduction_rate), float(time_step), rec, onehot,
                      np.empty(pos.shape), GH)
        if travel:
            G += travel_headings_vjp(pos, GH)
            GH = None
        out.append((G, GH))
    return out


def per_target_position_gradients(positions, targets, growth_rate, reduction_rate, initial,
                                  radius, time_step, obstacles=None, sensing=None):
    """``dJ_m/ds`` for every target m (``J_m = int Q_m dt``): a list of ``(N, K+1, 2)``
    arrays, one forward pass and one reverse pass per target (thesis eq. 3.57, sec. 5.2);
    positions alone, as :func:`cost_and_position_gradient`."""
    return [G for G, _ in per_target_gradients(positions, targets, growth_rate, reduction_rate,
                                                initial, radius, time_step, obstacles, sensing)]
