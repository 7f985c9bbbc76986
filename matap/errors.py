"""Exceptions of matap.

Every problem with user input (a file, a flag) is a :class:`MatapInputError`: its message is one
line that names the key or the value at fault. The command line turns it into exit status 2.
"""

from __future__ import annotations


class MatapInputError(ValueError):
    """Bad input from the user: one line, naming the key or value at fault."""


class FormatError(MatapInputError):
    """A file that breaks ``matap-instance/1`` or ``matap-plan/1`` (docs/formats.md).

    Parameters
    ----------
    where
        Path of the offending key inside the document, e.g. ``tasks[3].duration``.
    message
        What is wrong, including the offending value.
    """

    def __init__(self, where: str, message: str):
        self.where = where
        self.detail = message
        super().__init__(f"{where}: {message}" if where else message)


class OptionError(MatapInputError):
    """An option that a method does not declare (``matap.methods.check_options``).

    ``option`` is the option's name (the command line turns it into its flag), ``detail`` the
    rest of the message.
    """

    def __init__(self, method: str, option: str, accepted: tuple[str, ...]):
        self.method = method
        self.option = option
        self.detail = (f"method {method!r} has no option {option!r} "
                       f"(its options: {', '.join(accepted) or 'none'})")
        super().__init__(f"option {option}: {self.detail}")
