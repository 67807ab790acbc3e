"""J and its gradient with the thesis' linear detection, held to stored values.

The numbers in ``data/sensing_reference.json`` were computed by the engine as it was before
the sensing seam (commit fc91cb2, where the detection formula was written out in every
kernel): J and ``dJ/dz`` of every example at ``Problem.initial(0)`` (full horizon), and
``cost_and_position_gradient`` on cases that take the other kernel paths (the grid's lazy
stepping with many targets, line of sight, few targets: the plain loop, moving targets, an
agent exactly on a target). The seam must reproduce them to 1e-12 relative.

Regenerate (only on purpose, e.g. after a deliberate change of the model) with
``PYTHONPATH=src python tests/test_sensing_reference.py --write``.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

import persistmon as pm
from persistmon import uncertainty as unc

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = sorted((ROOT / "examples").glob("*.toml")) + sorted(
    (ROOT / "examples" / "thesis").glob("*.toml"))
DATA = Path(__file__).resolve().parent / "data" / "sensing_reference.json"
REL = 1e-12


def example_values(path: Path) -> tuple[float, np.ndarray]:
    P = pm.Problem(pm.load_scenario(path))
    J, g = P.cost_and_gradient(P.initial(0))
    return float(J), np.asarray(g, dtype=float)


def _walks(rng, n_agents, n_points, lo, hi, step=0.05):
    start = rng.uniform(lo, hi, (n_agents, 1, 2))
    return start + np.cumsum(rng.normal(0.0, step, (n_agents, n_points, 2)), axis=1)


def kernel_cases() -> dict[str, tuple]:
    """``name: (args, kw)`` of :func:`persistmon.uncertainty.cost_and_position_gradient`."""
    rng = np.random.default_rng(13)
    cases: dict[str, tuple] = {}
    # 100 targets, 4 agents: the grid with lazy (closed-form) stepping between detections
    M = 100
    tgt = rng.uniform(1.0, 9.0, (M, 2))
    pos = _walks(rng, 4, 3001, 1.0, 9.0)
    growth, q0 = rng.uniform(0.05, 0.3, M), rng.uniform(0.0, 2.0, M)
    radius = np.array([1.0, 1.3, 0.8, 1.1])
    cases["lazy-grid"] = ((pos, tgt, growth, 3.0, q0, radius, 0.01), {})
    # the same with two obstacles blocking the line of sight
    obs = np.array([[4.0, 4.0, 0.8], [6.5, 3.0, 0.5]])
    cases["lazy-grid-sight"] = ((pos, tgt, growth, 3.0, q0, radius, 0.01),
                                {"obstacles": obs})
    # 20 targets: the grid's dense stepping, with line of sight
    cases["dense-grid-sight"] = ((pos[:2], tgt[:20], growth[:20], 3.0, q0[:20], radius[:2],
                                  0.01), {"obstacles": obs})
    # 5 targets: the plain loop, where Q clips (small growth, strong reduction)
    cases["plain-clips"] = ((pos[:3, :2001], tgt[:5], 0.02 * growth[:5], 5.0, 0.2 * q0[:5],
                             radius[:3], 0.01), {})
    # moving targets (a track per step): the plain loop
    t = np.arange(2001) * 0.01
    track = tgt[None, :12] + 0.3 * np.stack([np.cos(t), np.sin(t)], -1)[:, None, :]
    cases["moving"] = ((pos[:2, :2001], track, growth[:12], 3.0, q0[:12], radius[:2], 0.01),
                       {})
    # an agent passing exactly over a target (D = 0 at a step), both paths
    line = np.stack([np.linspace(0.0, 4.0, 401), np.full(401, 2.0)], -1)
    other = np.stack([np.linspace(2.0, 2.0, 401), np.linspace(0.5, 3.5, 401)], -1)
    on = np.stack([line, other])
    grid_t = np.array([[x, y] for y in (1.0, 2.0, 3.0) for x in (1.0, 2.0, 3.0)])
    cases["on-target"] = ((on, grid_t, np.full(9, 0.1), 3.0, np.ones(9),
                           np.array([1.0, 1.2]), 0.01), {})
    cases["on-target-plain"] = ((on, grid_t[:5], np.full(5, 0.1), 3.0, np.ones(5),
                                 np.array([1.0, 1.2]), 0.01), {})
    return cases


def kernel_values(name: str) -> tuple[float, np.ndarray]:
    """J and, of ``dJ/ds`` ``(N, K+1, 2)``, its projections on 4 fixed random directions, its
    norm and its number of nonzero entries (the pairs in range): small enough to store."""
    args, kw = kernel_cases()[name]
    J, G = unc.cost_and_position_gradient(*args, **kw)
    g = np.asarray(G, dtype=float).ravel()
    V = np.random.default_rng(0).normal(size=(g.size, 4))
    return float(J), np.concatenate([g @ V, [np.linalg.norm(g), np.count_nonzero(g)]])


def _stored() -> dict:
    return json.loads(DATA.read_text())


def _close(J, g, ref):
    Jr, gr = ref["J"], np.asarray(ref["grad"], dtype=float).reshape(np.shape(g))
    assert J == pytest.approx(Jr, rel=REL, abs=0.0)
    scale = max(float(np.abs(gr).max()), 1e-300)
    assert np.linalg.norm(g - gr) <= REL * max(float(np.linalg.norm(gr)), 1e-300)
    assert np.all(np.abs(g - gr) <= REL * np.abs(gr) + REL * scale)


@pytest.mark.parametrize("path", EXAMPLES, ids=lambda p: p.stem)
def test_example_cost_and_gradient_as_stored(path):
    ref = _stored()["examples"][path.relative_to(ROOT / "examples").as_posix()]
    J, g = example_values(path)
    _close(J, g, ref)


@pytest.mark.parametrize("name", sorted(kernel_cases()))
def test_kernel_cost_and_gradient_as_stored(name):
    J, g = kernel_values(name)
    ref = _stored()["kernels"][name]
    assert J == pytest.approx(ref["J"], rel=REL, abs=0.0)
    gr = np.asarray(ref["grad"])
    # a projection on v to REL of ||g|| ||v|| (~ sqrt(size))
    scale = gr[4] * np.sqrt(len(args_of(name)[0][0].ravel()))
    assert np.all(np.abs(g[:4] - gr[:4]) <= REL * scale)
    assert g[4] == pytest.approx(gr[4], rel=REL)
    assert g[5] == gr[5]


def args_of(name):
    return kernel_cases()[name]


def test_every_example_has_stored_values():
    assert sorted(_stored()["examples"]) == sorted(
        p.relative_to(ROOT / "examples").as_posix() for p in EXAMPLES)


def _write() -> None:
    out = {"examples": {}, "kernels": {}}
    for path in EXAMPLES:
        J, g = example_values(path)
        out["examples"][path.relative_to(ROOT / "examples").as_posix()] = {
            "J": J, "grad": g.tolist()}
    for name in kernel_cases():
        J, G = kernel_values(name)
        out["kernels"][name] = {"J": J, "grad": G.ravel().tolist()}
    DATA.parent.mkdir(exist_ok=True)
    tmp = DATA.with_suffix(".tmp")
    tmp.write_text(json.dumps(out, indent=0))
    tmp.replace(DATA)


if __name__ == "__main__" and "--write" in sys.argv:
    _write()
