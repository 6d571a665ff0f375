"""User-facing errors: the CLI prints them as one line and exits non-zero."""


class ScatterlibError(Exception):
    """A problem the user can fix (bad input, missing device, unwritable output).

    The CLI prints ``scatterlib: error: <message>`` and exits with status 2;
    no traceback is shown.
    """
