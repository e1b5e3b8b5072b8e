"""The one exception type leopol raises for bad input.

Every user-facing entry point (CLI, operators, batch jobs) catches :class:`LeopolError` and
turns it into a clear message: the CLI prints it and exits with status 2, operators call
``self.report({'ERROR'}, str(err))`` and return ``{'CANCELLED'}``.
"""


class LeopolError(ValueError):
    """Invalid input or an impossible request; the message names the parameter at fault."""
