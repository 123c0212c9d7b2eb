"""The one error type of scene loading: bad input named by file, field and value."""
from __future__ import annotations


class SceneError(ValueError):
    """A scene file or scene description is wrong; the message names the file, field and value.

    The CLI turns it into exit code 2 with the message, never a traceback.
    """


def where(source, field: str, line: int | None = None) -> str:
    """``"file.xml:12: field"``-style prefix for error messages."""
    place = str(source) if source is not None else "<scene>"
    if line is not None:
        place += f":{line}"
    return f"{place}: {field}"
