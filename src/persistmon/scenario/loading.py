"""Reading a scenario: the TOML file (bounded by the memory it would take) or a parsed mapping,
through the schema's tables in order, to a validated :class:`~persistmon.scenario.Scenario`.
"""

from __future__ import annotations

import math
import os
import stat
import tomllib
from collections.abc import Mapping
from importlib.resources import files
from pathlib import Path
from typing import Any

from . import memory
from .agents import read_agent, read_line_of_sight, read_team_model
from .area import read_mission
from .checker import Checker, Raw, raise_error
from .data import Scenario
from .memory import check_estimate, estimate_raw, memory_estimate
from .obstacles import in_area, read_obstacle
from .targets import check_cost, read_targets, read_uncertainty

#: the known keys of each table, in the order they are listed in messages
TOP_KEYS = ("name", "description", "mission", "uncertainty", "sensing", "targets",
            "target_grid", "agents", "obstacles")


DEFAULT_SCENARIO = "thesis-multi-agent.toml"


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario TOML file (schema version 1).

    Messages name the file by ``path`` as given; ``Scenario.name`` defaults to the file's stem
    and ``Scenario.source`` is ``str(path)``.

    Raises:
        ScenarioError: the file cannot be read, is not TOML, or a field is wrong.
    """
    source = str(path)
    raw = _read_bounded(source, Path(path))
    try:
        data = tomllib.loads(raw.decode("utf-8"))
    except UnicodeDecodeError as exc:
        raise_error(f"{source}: invalid TOML: not UTF-8 text ({exc})")
    except tomllib.TOMLDecodeError as exc:
        raise_error(f"{source}: invalid TOML: {exc}")
    except ValueError as exc:  # an integer of more than 4300 digits
        raise_error(f"{source}: invalid TOML: {exc}")
    return _parse(data, source, source=source, default_name=Path(path).stem)


def _read_bounded(source: str, path: Path) -> bytes:
    """The file's bytes, at most :func:`max_file_bytes` of them: a regular file or a pipe
    (``<(...)``), not a device (``/dev/zero`` would be read forever)."""
    # memory's functions looked up when called (the tests replace memory.available_memory)
    limit = memory.max_file_bytes()
    try:
        with open(path, "rb") as fh:
            mode = os.fstat(fh.fileno()).st_mode
            if not (stat.S_ISREG(mode) or stat.S_ISFIFO(mode)):
                kind = ("a directory" if stat.S_ISDIR(mode) else
                        "a character device" if stat.S_ISCHR(mode) else
                        "a block device" if stat.S_ISBLK(mode) else
                        "a socket" if stat.S_ISSOCK(mode) else "not a regular file")
                raise_error(f"{source}: cannot read scenario file (it is {kind}, not a file)")
            raw = fh.read(limit + 1)
    except OSError as exc:
        raise_error(f"{source}: cannot read scenario file ({exc.strerror or exc})")
    if len(raw) > limit:
        raise_error(f"{source}: cannot read scenario file (larger than "
                    f"{memory.show_bytes(limit)}: its parsed form would not fit in the "
                    f"{memory.show_bytes(memory.available_memory())} of memory available)")
    return raw


def parse_scenario(data: Mapping[str, Any], source: str | None = None) -> Scenario:
    """Validate an already-parsed TOML mapping (schema version 1).

    Args:
        data: the mapping, as ``tomllib`` gives it.
        source: names the data in error messages (``"<scenario>"`` if ``None``) and is kept as
            ``Scenario.source``. ``Scenario.name`` defaults to ``"scenario"``.
    """
    where = "<scenario>" if source is None else source
    return _parse(data, where, source=source, default_name="scenario")


def default_scenario_path() -> Path:
    """The packaged thesis scenario (two agents, 25 targets; thesis section 5.3)."""
    resource = files("persistmon") / "scenarios" / DEFAULT_SCENARIO
    return resource if isinstance(resource, Path) else Path(str(resource))


def load_default_scenario() -> Scenario:
    """Load :func:`default_scenario_path`."""
    return load_scenario(default_scenario_path())


def _parse(data: Mapping[str, Any], where: str, *, source: str | None,
           default_name: str) -> Scenario:
    check = Checker(where)
    data = check.table(data, "scenario")
    check.known(data, "", TOP_KEYS)
    name = check.string(data, "name", default_name)
    description = check.string(data, "description", "")

    mission = read_mission(check, data)
    growth, reduction, initial = read_uncertainty(check, data)
    agent_tables = check.tables(data.get("agents", []), "agents")

    def precheck(count: int, moving: bool) -> None:
        # before the grid's targets and the families are built: they may be what is large
        check_estimate(check, estimate_raw(mission, count, agent_tables, moving,
                                           "target_grid" in data))

    targets = read_targets(check, data, mission, growth, initial, precheck)
    for i, (target, overridden) in enumerate(targets):
        if not reduction > target.growth_rate:
            at = f"targets[{i}].growth_rate" if overridden else "uncertainty.growth_rate"
            check.fail("uncertainty.reduction_rate", "must be > every growth rate",
                       Raw(f"{reduction!r} <= {target.growth_rate!r} at {at}"))
        if target.believed_growth_rate is not None and not reduction > target.believed_growth_rate:
            check.fail(f"targets[{i}].believed_growth_rate", "must be < uncertainty.reduction_rate",
                       Raw(f"{target.believed_growth_rate!r} >= {reduction!r}"))
    check_cost(check, mission, [t for t, _ in targets], initial, growth)
    team_model = read_team_model(check, data)
    agents = tuple(read_agent(check, table, f"agents[{i}]", mission, team_model)
                   for i, table in enumerate(agent_tables))
    if not agents:
        check.fail("agents", "must have at least one agent ([[agents]])")
    obstacles = tuple(read_obstacle(check, table, f"obstacles[{i}]", mission, check.frame)
                      for i, table in enumerate(check.tables(data.get("obstacles", []),
                                                             "obstacles")))
    kept = in_area(check, mission, [t for t, _ in targets],
                   len(data.get("targets", [])), agents, obstacles)
    for i, agent in enumerate(agents):
        if agent.start is None:
            continue
        for j, obstacle in enumerate(obstacles):
            if obstacle.polygon is not None:
                continue  # checked against its outline (in_area)
            gap = math.hypot(agent.start[0] - obstacle.x, agent.start[1] - obstacle.y)
            if gap < obstacle.radius:
                check.fail(f"agents[{i}].start", f"is inside obstacles[{j}] (centre "
                           f"{obstacle.x:g}, {obstacle.y:g}, radius {obstacle.radius:g}; the "
                           f"start is {gap:.3g} from its centre)", list(agent.start))
    line_of_sight = read_line_of_sight(check, data)
    scenario = Scenario(mission=mission, targets=tuple(kept), agents=agents,
                        reduction_rate=reduction, obstacles=obstacles,
                        line_of_sight=line_of_sight, name=name, description=description,
                        source=source, frame=check.frame)
    check_estimate(check, memory_estimate(scenario))
    return scenario
