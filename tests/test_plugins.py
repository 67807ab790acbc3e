"""Plug-ins by entry point: a family, a sensing model, a cost and a method defined outside
persistmon
(tests/plugins/persistmon_testplugin, found through its hand-written dist-info, no
installation) work by name in this process, in fresh worker processes (forkserver, a Dask
cluster) and through every command; the built-ins' entry points in pyproject.toml agree with
the registries, and the built-ins need no metadata at all."""

from __future__ import annotations

import configparser
import dataclasses
import json
import os
import re
import subprocess
import sys
import textwrap
import tomllib
import warnings
from importlib.metadata import EntryPoint
from pathlib import Path

import numpy as np
import pytest

import persistmon as pm
from persistmon import plugins
from persistmon.costs import COSTS, Coverage, Objective, cost_names
from persistmon.optimize import DESCRIPTIONS, OPTIMIZERS, OPTIONS, method_names, optimize
from persistmon.problem import Problem
from persistmon.sensing import LINEAR, MODELS
from persistmon.trajectories import FAMILIES, make_family

ROOT = Path(__file__).resolve().parents[1]
PLUGIN = "persistmon_testplugin"

CIRCLES = """
name = "circles"
[mission]
width = 6.0
height = 6.0
horizon = 6.0
time_step = 0.05
[uncertainty]
growth_rate = 0.1
reduction_rate = 3.0
initial = 1.0
[target_grid]
x = [1.0, 5.0]
y = [1.0, 5.0]
shape = [3, 3]
[[agents]]
sensing_radius = 1.0
trajectory = "circle"
[[agents]]
sensing_radius = 1.0
trajectory = "circle"
sensing = { model = "short-linear" }  # or for the whole team: [sensing] model = "short-linear"
"""


def _plugin_modules() -> list[str]:
    return sorted(m for m in sys.modules if m.split(".")[0] == PLUGIN)


def _forget(registry, name):
    """Drop ``name`` from a registry and the plug-in's modules from ``sys.modules``, so the
    next lookup must go through the entry point again; and the plug-in's family and sensing
    model from theirs, since those classes belong to the modules dropped (kept, a scenario
    loaded later would hold instances of a class its module no longer has, which do not
    pickle to worker processes)."""
    for reg, own in ((registry, name), (FAMILIES, "circle"), (MODELS, "short-linear")):
        if own in reg.known():
            del reg[own]
    for module in _plugin_modules():
        del sys.modules[module]


@pytest.fixture
def circles(plugin_path, tmp_path_factory):
    """The circle scenario, loaded anew for each test: its agents hold instances of the
    plug-in's sensing model, whose class must be the one ``sys.modules`` has now (a test
    before may have made the registry import the plug-in again), or they do not pickle to
    worker processes."""
    path = tmp_path_factory.mktemp("circles") / "circles.toml"
    path.write_text(CIRCLES)
    return pm.load_scenario(path)


@pytest.fixture(scope="module")
def tiny():
    """The thesis two-agent grid (Fourier agents) on a 6 s horizon, coarse steps."""
    scn = pm.load_scenario(ROOT / "examples/thesis-multi-agent.toml")
    return dataclasses.replace(scn, mission=dataclasses.replace(scn.mission, horizon=6.0,
                                                                time_step=0.05))


def _env() -> dict[str, str]:
    """The environment of a subprocess: this checkout's source and the plug-in on
    PYTHONPATH (the fixture put the plug-in there), with absolute paths."""
    parts = [str(Path(p).resolve()) for p in os.environ.get("PYTHONPATH", "").split(os.pathsep)
             if p]
    return {**os.environ, "PYTHONPATH": os.pathsep.join([*parts, str(ROOT / "src")])}


# -- the built-ins --------------------------------------------------------------------------
def _declared() -> dict[str, dict[str, str]]:
    with open(ROOT / "pyproject.toml", "rb") as f:
        table = tomllib.load(f)["project"]["entry-points"]
    return {group: dict(table.get(group, {})) for group in plugins.GROUPS.values()}


def test_pyproject_declares_every_builtin_and_only_them():
    """The [project.entry-points] tables name each built-in by its own module and name (an
    entry point that names another object would shadow nothing and load something else)."""
    declared = _declared()
    builtin = {
        plugins.GROUPS["families"]: {n: plugins.target_of(FAMILIES[n]) for n in FAMILIES.known()},
        plugins.GROUPS["sensing"]: {n: plugins.target_of(MODELS[n]) for n in MODELS.known()},
        plugins.GROUPS["costs"]: {n: plugins.target_of(COSTS[n].make) for n in COSTS.known()
                                  if COSTS[n].alias_of_method is None},
        plugins.GROUPS["methods"]: {n: plugins.target_of(OPTIMIZERS[n])
                                    for n in OPTIMIZERS.known()},
    }
    for group, names in builtin.items():
        assert declared[group] == names, group
    for group, names in declared.items():
        registry = {plugins.GROUPS["families"]: FAMILIES, plugins.GROUPS["sensing"]: MODELS,
                    plugins.GROUPS["costs"]: COSTS, plugins.GROUPS["methods"]: OPTIMIZERS}[group]
        for name, value in names.items():
            loaded = EntryPoint(name, value, group).load()
            assert loaded is (registry[name].make if registry is COSTS else registry[name])
    assert "point-to-point" not in declared[plugins.GROUPS["costs"]]  # an alias, not a cost


@pytest.mark.slow
def test_builtins_need_no_metadata():
    """A source checkout on PYTHONPATH with no entry points at all (no installed metadata)
    has every built-in, and optimizes."""
    code = textwrap.dedent(f"""
        import dataclasses, importlib.metadata as md
        md.entry_points = lambda **kw: md.EntryPoints([])
        import persistmon as pm
        from persistmon.costs import cost_names
        from persistmon.optimize import OPTIMIZERS, optimize
        from persistmon.sensing import MODELS
        from persistmon.trajectories import FAMILIES
        print(repr((sorted(FAMILIES), sorted(MODELS), cost_names(), sorted(OPTIMIZERS))))
        scn = pm.load_scenario({str(ROOT / "examples/thesis-single-agent.toml")!r})
        scn = dataclasses.replace(scn, mission=dataclasses.replace(scn.mission, horizon=4.0,
                                                                   time_step=0.05))
        res = optimize(scn, "lbfgsb", iterations=2)
        print(res.cost < res.initial_cost)
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env={**os.environ, "PYTHONPATH": str(ROOT / "src")}, cwd=ROOT,
                         check=True).stdout.splitlines()
    declared = _declared()
    assert out[0] == repr((sorted(declared[plugins.GROUPS["families"]]),
                           sorted(declared[plugins.GROUPS["sensing"]]),
                          list(declared[plugins.GROUPS["costs"]]),
                          sorted(declared[plugins.GROUPS["methods"]])))
    assert out[1] == "True"


# -- finding plug-ins by name ---------------------------------------------------------------
@pytest.mark.parametrize("registry, name, module", [
    (FAMILIES, "circle", "circle"), (MODELS, "short-linear", "sensing"), (COSTS, "pull", "pull"),
    (OPTIMIZERS, "normalized-steps", "steps")])
def test_a_name_not_known_is_found_by_its_entry_point(plugin_path, registry, name, module):
    """Nothing imported the plug-in: asking for the name loads its entry point (only that
    module), whether the module was never imported or was imported before and the name
    forgotten (the decorator then does not run again)."""
    _forget(registry, name)
    assert name not in registry.known() and not _plugin_modules()
    assert name in registry
    assert _plugin_modules() == [PLUGIN, f"{PLUGIN}.{module}"]
    assert name in list(registry)
    del registry[name]  # the module stays imported
    assert registry[name] is not None
    assert name in registry.known()


def test_the_method_brings_its_description_and_options(plugin_path):
    _forget(OPTIMIZERS, "normalized-steps")
    for table in (DESCRIPTIONS, OPTIONS):
        table.pop("normalized-steps", None)
    assert dict(OPTIONS["normalized-steps"]) == {"eta": 0.1, "min_eta": 1e-6}
    assert "test plug-in" in DESCRIPTIONS["normalized-steps"]
    assert OPTIMIZERS["normalized-steps"].optimizer_name == "normalized-steps"
    assert "normalized-steps" in method_names()
    assert "pull" in cost_names() and "circle" in FAMILIES and "short-linear" in MODELS


def test_unknown_names_stay_unknown(plugin_path):
    assert "no-such-family" not in FAMILIES
    with pytest.raises(KeyError):
        OPTIMIZERS["no-such-method"]
    with pytest.raises(ValueError, match="unknown trajectory 'no-such-family'; choose one of: "
                                         "fourier, ellipse, lissajous, spline, circle"):
        make_family("no-such-family")


BROKEN = """\
[persistmon.families]
missing = no_such_module.anywhere:Family
not-a-family = persistmon_testplugin.pull:Pull
wrong-kind = persistmon_testplugin.circle:CircleFamily

[persistmon.sensing]
blurry = persistmon_broken:Blurry

[persistmon.methods]
undecorated = persistmon_testplugin.pull:Pull
"""

#: a model with a formula of its own: the kernels have no branch for it
GAUSSIAN = """\
from persistmon.sensing import Linear


class Blurry(Linear):
    name = "blurry"
    kind = 7
"""


@pytest.fixture
def broken(plugin_path, tmp_path, monkeypatch):
    """A second plug-in distribution whose entry points are all wrong."""
    info = tmp_path / "persistmon_broken-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: persistmon-broken\n"
                                   "Version: 0.1\n")
    (info / "entry_points.txt").write_text(BROKEN)
    (tmp_path / "persistmon_broken.py").write_text(GAUSSIAN)
    monkeypatch.syspath_prepend(str(tmp_path))
    yield
    for name in ("missing", "not-a-family", "wrong-kind"):
        if name in FAMILIES.known():
            del FAMILIES[name]
    sys.modules.pop("persistmon_broken", None)


@pytest.mark.parametrize("name, message", [
    ("missing", "'no_such_module.anywhere:Family' in group 'persistmon.families' "
                r"\(distribution 'persistmon-broken'\) cannot be loaded: ModuleNotFoundError"),
    ("not-a-family", "is not a trajectory family: expected a subclass of "
                     "persistmon.trajectories.TrajectoryFamily"),
    ("wrong-kind", "is not a trajectory family: its kind is 'circle', not the entry point's "
                   "name 'wrong-kind'"),
])
def test_a_broken_entry_point_says_which_and_why(broken, name, message):
    with pytest.raises(plugins.PluginError, match=message):
        FAMILIES[name]
    with pytest.warns(RuntimeWarning, match=message):
        assert name not in FAMILIES
    with pytest.raises(plugins.PluginError, match=message):
        make_family(name)


def test_a_sensing_model_needs_a_compiled_formula(broken):
    from persistmon.sensing import make_model

    reason = "is not a sensing model: its kind 7 is none the kernels compile"
    with pytest.raises(plugins.PluginError, match=reason):
        MODELS["blurry"]
    with pytest.warns(RuntimeWarning, match=reason), \
            pytest.raises(ValueError, match="unknown sensing model 'blurry'"):
        make_model("blurry")


def test_a_broken_entry_point_is_skipped_in_listings(broken):
    with pytest.warns(RuntimeWarning) as caught:
        names = list(FAMILIES)
    assert names[:4] == ["fourier", "ellipse", "lissajous", "spline"] and "circle" in names
    assert not {"missing", "not-a-family", "wrong-kind"} & set(names)
    assert len({str(w.message) for w in caught}) == 3
    with pytest.warns(RuntimeWarning, match="expected a function decorated with "
                                            "persistmon.optimize.register"), \
            pytest.raises(ValueError, match="unknown method 'undecorated'"):
        optimize(pm.load_scenario(ROOT / "examples/thesis-single-agent.toml"), "undecorated")


def test_a_plugin_cannot_take_a_builtin_name(plugin_path, tmp_path, monkeypatch):
    info = tmp_path / "persistmon_shadow-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: persistmon-shadow\n"
                                   "Version: 0.1\n")
    (info / "entry_points.txt").write_text(
        "[persistmon.methods]\nlbfgsb = persistmon_testplugin.steps:normalized_steps\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    real = OPTIMIZERS["lbfgsb"]
    with pytest.warns(RuntimeWarning, match="'lbfgsb' = 'persistmon_testplugin.steps:"
                                            "normalized_steps'.* is ignored"):
        list(OPTIMIZERS)
    assert OPTIMIZERS["lbfgsb"] is real
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        del sys.path[0]  # the shadowing distribution gone: a listing warns no more
        list(OPTIMIZERS)
        sys.path.insert(0, str(tmp_path))


# -- the plug-ins' gradients ----------------------------------------------------------------
def test_circle_jacobian_is_the_derivative_of_its_curve(plugin_path):
    fam = make_family("circle")
    z = np.array([3.0, 2.5, 1.2, 0.4])
    rho = np.linspace(0.0, 1.0, 7)
    h = 1e-6
    for d in (0, 1):
        jac = fam.jacobian(z, rho, d)
        for p in range(fam.size):
            e = np.zeros(fam.size)
            e[p] = h
            fd = (fam.curve(z + e, rho, d) - fam.curve(z - e, rho, d)) / (2 * h)
            np.testing.assert_allclose(jac[..., p], fd, rtol=1e-7, atol=1e-8)
    # the rho-derivatives are derivatives too
    np.testing.assert_allclose(fam.curve(z, rho, 1),
                               (fam.curve(z, rho + h) - fam.curve(z, rho - h)) / (2 * h),
                               rtol=1e-7, atol=1e-7)
    np.testing.assert_allclose(fam.curve(z, rho, 2),
                               (fam.curve(z, rho + h, 1) - fam.curve(z, rho - h, 1)) / (2 * h),
                               rtol=1e-6, atol=1e-6)


def _central(f, x, h):
    g = np.zeros_like(x)
    for i in range(len(x)):
        e = np.zeros_like(x)
        e[i] = h
        g[i] = (f(x + e) - f(x - e)) / (2 * h)
    return g


def test_exact_J_gradient_on_circles(circles):
    """persistmon's IPA gradient of J through the plug-in family, against central
    differences (at a point where no detection starts or ends within the step)."""
    x = pm.initial_parameters(circles, seed=3)
    J, g = pm.cost_and_gradient(circles, x)
    assert np.isfinite(J) and g.shape == x.shape
    np.testing.assert_allclose(g, _central(lambda y: pm.cost(circles, y), x, 1e-6),
                               rtol=1e-5, atol=1e-6 * abs(J))


def test_exact_pull_gradient(circles):
    """The plug-in cost's gradient, in the positions and (through the pullback) in the
    parameters, against central differences."""
    P = Problem(circles)
    term = COSTS["pull"].term({"x": 2.0, "y": 4.0})
    pos = P.positions(P.initial(1))
    value, G = term.evaluate(P, pos, True)
    rng = np.random.default_rng(0)
    for _ in range(5):
        n, k, a = rng.integers(pos.shape[0]), rng.integers(pos.shape[1]), rng.integers(2)
        e = np.zeros_like(pos)
        e[n, k, a] = 1e-6
        fd = (term.evaluate(P, pos + e, False)[0] - term.evaluate(P, pos - e, False)[0]) / 2e-6
        assert G[n, k, a] == pytest.approx(fd, rel=1e-6, abs=1e-12)
    obj = Objective(P, [(1.0, term), (0.5, Coverage())])
    z = P.initial(1)
    grad = obj.evaluate(z).gradient
    np.testing.assert_allclose(grad, _central(lambda y: obj.evaluate(y, False).value, z, 1e-6),
                               rtol=1e-5, atol=1e-6 * obj.evaluate(z, False).value)


def test_short_linear_slope_is_the_derivative_of_its_detection(plugin_path):
    model = MODELS["short-linear"]()
    D = np.array([0.05, 0.2, 0.4, 0.6, 0.69])  # inside the support 0.7 (the kink at 0.7)
    h = 1e-7
    fd = (model.detection(D + h, 1.0) - model.detection(D - h, 1.0)) / (2 * h)
    np.testing.assert_allclose(model.slope(D, 1.0), fd, rtol=1e-7)
    assert model.detection(0.7, 1.0) == 0.0 and model.detection(0.0, 1.0) == 1.0


def test_the_plugin_sensing_model_reaches_the_kernels(circles):
    """'short-linear' is the linear model over 70% of the radius: J and its exact gradient
    are those of a linear agent of radius 0.7 r (the kernels, their culling and the reverse
    pass ask the model for its constants and support)."""
    assert [type(m).__name__ for m in Problem(circles).sensors] == ["Linear", "ShortLinear"]
    second = circles.agents[1]
    shorter = dataclasses.replace(circles, agents=(circles.agents[0], dataclasses.replace(
        second, sensing=LINEAR, sensing_radius=0.7 * second.sensing_radius)))
    assert Problem(shorter).sensors == (LINEAR, LINEAR)
    for seed in (0, 3):
        x = pm.initial_parameters(circles, seed=seed)
        J, g = pm.cost_and_gradient(circles, x)
        J_ref, g_ref = pm.cost_and_gradient(shorter, x)
        assert J == pytest.approx(J_ref, rel=1e-12)
        np.testing.assert_allclose(g, g_ref, rtol=1e-10, atol=1e-12 * abs(J))
        assert J != pytest.approx(pm.cost(dataclasses.replace(
            circles, agents=(circles.agents[0], dataclasses.replace(
                second, sensing=LINEAR))), x), rel=1e-6)


def test_sensing_model_in_the_scenario(circles, tmp_path):
    from persistmon.errors import ScenarioError
    from persistmon.results import scenario_toml
    from persistmon.scenario import parse_scenario

    again = parse_scenario(tomllib.loads(scenario_toml(circles)))
    assert [a.sensing_model for a in again.agents] == ["linear", "short-linear"]
    assert "sensing_model" not in scenario_toml(dataclasses.replace(
        circles, agents=(circles.agents[0],)))
    bad = tmp_path / "bad.toml"
    bad.write_text(CIRCLES.replace('"short-linear"', '"cone"'))
    with pytest.raises(ScenarioError) as info:
        pm.load_scenario(bad)
    assert str(info.value) == (f"{bad}: agents[1].sensing.model must be one of: linear, "
                               "quadratic, gaussian, camera, short-linear (got 'cone')")


# -- through optimize, compare and the CLI, in this process ---------------------------------
def test_lbfgsb_and_the_plugin_method_on_circles(circles):
    for method in ("lbfgsb", "normalized-steps"):
        res = optimize(circles, method, iterations=6, seed=1)
        assert res.cost < res.initial_cost, method
        assert res.feasible
        assert res.parameter_names[:4] == ["agent0.cx", "agent0.cy", "agent0.radius",
                                           "agent0.phase"]
        assert res.cost == pytest.approx(pm.cost(circles, res.parameters), rel=1e-12)


def test_the_plugin_method_on_a_builtin_family(tiny, plugin_path):
    res = optimize(tiny, "normalized-steps", iterations=5, seed=0, options={"eta": 0.2})
    assert res.cost < res.initial_cost and res.feasible
    assert res.method == "normalized-steps"
    with pytest.raises(ValueError, match="unknown option 'step'.*eta \\(default 0.1\\)"):
        optimize(tiny, "normalized-steps", options={"step": 1.0})


def test_the_plugin_cost_is_what_is_minimized(circles):
    """With cost 'pull' the objective (the pull plus the penalties) falls and the agents' last
    iterate is nearer the point than the start; the reported cost is still J (and the
    returned plan the iterate of least J, as for every cost)."""
    res = optimize(circles, "lbfgsb", iterations=10, seed=2, cost="pull",
                   options={"x": 1.5, "y": 4.5})
    assert res.extra["cost_function"] == "pull"
    objective = [h["objective"] for h in res.history]
    assert objective[-1] < 0.5 * objective[0]

    def distance(x):
        return float(np.mean(np.linalg.norm(pm.positions(circles, x) - (1.5, 4.5), axis=-1)))

    assert distance(res.snapshots[-1][1]) < 0.8 * distance(res.initial_parameters)
    assert res.cost == pytest.approx(pm.cost(circles, res.parameters), rel=1e-12)
    with pytest.raises(ValueError, match="unknown option 'x'"):
        optimize(circles, "lbfgsb", iterations=1, options={"x": 1.0})


def test_compare_runs_the_plugin_method_on_circles(circles):
    from persistmon.compare import compare

    cmp = compare(circles, ["tsp", "lbfgsb", "normalized-steps"], iterations=4)
    assert set(cmp.results) == {"tsp", "lbfgsb", "normalized-steps"}
    res = cmp.results["normalized-steps"]
    assert res.cost < res.initial_cost


def test_default_on_circles(circles):
    """The default method (tour starts, continuation) on a family that gives only the
    required methods: the tour starts are fitted by the family protocol's generic fit."""
    res = optimize(circles, iterations=5, starts=3, seed=0)
    assert res.feasible and res.cost < res.initial_cost
    labels = [s["label"] for s in res.starts]
    assert {"partitioned", "shared"} <= set(labels)  # the tours through the targets
    assert not any(s.get("skipped") for s in res.starts)


def test_simulate_on_circles(circles):
    """Closed loop with a re-plan every 2 s: every re-plan pins the circle to where the
    agent is (the family protocol's generic shift)."""
    sim = pm.simulate(circles, replan_every=2.0, iterations=4, starts=2, replan_iterations=4,
                      reference=False)
    assert len(sim.replans) == 2
    assert sim.feasibility["feasible"]
    np.testing.assert_allclose(sim.positions[:, 0], sim.first_plan.positions[:, 0])


# -- fresh processes: only the entry point can find the plug-in -----------------------------
def _probe_modules():
    return sorted(m for m in sys.modules if m.split(".")[0] == "persistmon_testplugin")


@pytest.mark.slow
def test_dask_workers_find_the_plugins_by_entry_point(circles):
    """Dask workers (fresh processes, processes=True) are handed the scenario and the names
    'circle', 'pull' and 'normalized-steps' only; they import the plug-in through its entry
    points, and give the result of the in-process run."""
    import distributed

    kw = {"iterations": 4, "starts": 2, "seed": 5, "cost": "pull"}
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        before = client.run(_probe_modules)
        a = optimize(circles, "normalized-steps", executor=client.get_executor(), **kw)
        after = client.run(_probe_modules)
    assert all(mods == [] for mods in before.values())
    every = {f"{PLUGIN}.{m}" for m in ("circle", "sensing", "pull", "steps")}
    assert any(every <= set(mods) for mods in after.values())
    b = optimize(circles, "normalized-steps", **kw)
    np.testing.assert_array_equal(a.parameters, b.parameters)
    assert a.cost == b.cost


@pytest.mark.slow
def test_forkserver_workers_find_the_plugins_by_entry_point(circles):
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    kw = {"iterations": 3, "starts": 2, "seed": 7}
    ctx = multiprocessing.get_context("forkserver")
    with ProcessPoolExecutor(max_workers=2, mp_context=ctx) as pool:
        assert pool.submit(_probe_modules).result() == []
        a = optimize(circles, "normalized-steps", executor=pool, **kw)
    b = optimize(circles, "normalized-steps", **kw)
    np.testing.assert_array_equal(a.parameters, b.parameters)


@pytest.mark.slow
def test_cli_optimize_and_compare_with_plugins(circles, tmp_path):
    scn = tmp_path / "circles.toml"
    scn.write_text(CIRCLES)

    def run(*args):
        return subprocess.run([sys.executable, "-m", "persistmon", *args], capture_output=True,
                              text=True, env=_env(), cwd=tmp_path)

    helped = run("optimize", "--help")
    assert helped.returncode == 0
    assert "normalized-steps" in helped.stdout and "pull:" in helped.stdout
    done = run("optimize", str(scn), "--method", "normalized-steps", "--cost", "pull",
               "--iterations", "3", "--workers", "2", "--quiet", "--out", str(tmp_path / "opt"))
    assert done.returncode == 0, done.stderr
    result = json.loads((tmp_path / "opt" / "result.json").read_text())
    assert result["method"] == "normalized-steps"
    cmp = run("compare", str(scn), "--methods", "lbfgsb,normalized-steps", "--iterations", "2",
              "--out", str(tmp_path / "cmp"))
    assert cmp.returncode == 0, cmp.stderr
    assert "normalized-steps" in cmp.stdout


# -- docs/extending.md quotes the plug-in as it is ------------------------------------------
def test_the_extending_page_quotes_the_plugin_as_it_is():
    text = (ROOT / "docs" / "extending.md").read_text()
    plugin = ROOT / "tests" / "plugins"
    sources = "\n".join(p.read_text() for p in [*sorted(plugin.rglob("*.py")), Path(__file__)])
    blocks = re.findall(r"```python\n(.*?)```", text, re.S)
    assert len(blocks) >= 7
    for block in blocks:
        assert block in sources, block[:200]
    listed = (plugin / "persistmon_testplugin-0.1.dist-info" / "entry_points.txt").read_text()
    assert re.findall(r"```ini\n(.*?)```", text, re.S) == [listed]
    tables = re.findall(r"```toml\n(.*?)```", text, re.S)
    assert tables[1] in CIRCLES  # the agent with the plug-in's family and sensing model
    declared = tomllib.loads(tables[0])
    ini = configparser.ConfigParser(delimiters=("=",))
    ini.optionxform = str
    ini.read_string(listed)
    assert declared["project"]["entry-points"] == {g: dict(ini[g]) for g in ini.sections()}
