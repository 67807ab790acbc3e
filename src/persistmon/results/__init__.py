"""The result of a run, and its JSON form (``persistmon-result/1``), written atomically.

A run folder is self-contained: :meth:`Result.write_json` writes the scenario it used beside
``result.json`` (``result.scenario.toml``: the scenario file's exact bytes, so its recorded
sha256 matches, or a TOML rendering of a scenario that was built in code), and
:func:`load_result` finds it there first. Reading a result is here and only here: every field
a reader uses is checked, and a wrong one is a :class:`ResultFileError` whose one-line message
names the file and the field.

The package, by what each part knows:

* ``result``: :class:`Result`, its JSON form (:func:`dumps`, the coordinates in the
  scenario's frame) and :func:`write_atomic`;
* ``reader``: reading a result back (:func:`load_result`, :func:`result_parameters`) and the
  checks of its fields.
"""

# writing a scenario back is toml_writer's; scenario_toml and scenario_bytes are re-exported,
# as callers import them here
from ..toml_writer import scenario_bytes, scenario_toml
from .reader import MAX_RESULT_BYTES, ResultFileError, load_result, result_parameters
from .result import (
    DEGREE_DECIMALS,
    FORMAT,
    METRE_DECIMALS,
    SCENARIO_SUFFIX,
    Result,
    count_iterations,
    dumps,
    file_sha256,
    write_atomic,
)

__all__ = [
    "DEGREE_DECIMALS", "FORMAT", "MAX_RESULT_BYTES", "METRE_DECIMALS", "SCENARIO_SUFFIX",
    "Result", "ResultFileError", "count_iterations", "dumps", "file_sha256", "load_result",
    "result_parameters", "scenario_bytes", "scenario_toml", "write_atomic",
]
