"""The ``persistmon`` command line: a thin layer over the Python API.

Every user error (a bad scenario, option or file) prints one line ``persistmon: error: ...``
on stderr and exits with status 2, without a traceback.

One module per group of commands, each command's arguments declared next to its handler:
:mod:`.run` (``evaluate``, ``optimize``, ``baseline``, ``compare``), :mod:`.simulate`
(``simulate``, ``animate``) and :mod:`.convert` (``export``, ``import``); what they share is in
:mod:`.common` (the usage error, argument types, summary lines) and :mod:`.folders` (output
folders); :mod:`.app` builds the parser and runs :func:`main`, the ``persistmon`` entry point.
"""

from .app import EXIT_INTERRUPTED, EXIT_TERMINATED, EXIT_USAGE, build_parser, main
from .common import UsageError
from .folders import output_dir, safe_folder_name

#: the name :func:`output_dir` had when the command line was one module (tests import it)
_output_dir = output_dir

__all__ = ["EXIT_INTERRUPTED", "EXIT_TERMINATED", "EXIT_USAGE", "UsageError", "build_parser",
           "main", "output_dir", "safe_folder_name"]
