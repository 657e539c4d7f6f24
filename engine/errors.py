"""The one exception type for bad input: it names the parameter, the value and what is allowed."""

from __future__ import annotations


VALUE_CHARACTERS = 120
"""A value longer than this is shortened in the message (it stays whole in ``error.value``)."""


class ConfigError(ValueError):
    """A parameter, file or file line the user gave is invalid.

    The command line turns it into a one-line message and exit code 2; the app shows it in the GUI.
    """

    def __init__(self, parameter: str, value: object, allowed: str) -> None:
        self.parameter = parameter
        self.value = value
        self.allowed = allowed
        try:
            shown = repr(value)
        except RecursionError:  # a list nested thousands deep (a sweep spec)
            shown = f"<a {type(value).__name__} nested too deep to show>"
        if len(shown) > VALUE_CHARACTERS:  # a 300-digit number, a whole file's line
            shown = f"{shown[:VALUE_CHARACTERS // 2]}...({len(shown)} characters)"
        super().__init__(f"{parameter}: {shown} is not allowed; {allowed}")
