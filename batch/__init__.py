"""The command line and the batch pipeline: inputs, orchestration and outputs.

``cli`` is the entry point (``batch``); each subcommand lives in a ``cmd_*`` module.
"""

__all__: list[str] = []
