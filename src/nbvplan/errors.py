"""The one error type for bad input, raised at every public boundary."""

from __future__ import annotations


class InputError(ValueError):
    """Bad input: names where it came from (a file, or an option) and which field is wrong.

    The CLI prints ``str(error)`` as one line and exits with code 2.

    Parameters
    ----------
    source : str
        The file path or command-line option the value came from ("" when neither applies).
    field : str
        The field, key or argument that is wrong, e.g. ``cameras[3].pitch_deg``.
    message : str
        What is wrong with it, in a few words.
    """

    def __init__(self, source: str, field: str, message: str):
        self.source = str(source)
        self.field = field
        self.message = message
        where = ": ".join(part for part in (self.source, field) if part)
        super().__init__(f"{where}: {message}" if where else message)
