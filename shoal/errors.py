"""User-facing errors. The CLI turns these into one line and an exit code; no traceback."""

from __future__ import annotations


class ShoalError(Exception):
    """Base of errors shown to the user as one message."""

    exit_code = 1


class ScenarioError(ShoalError):
    """A scenario (or problem) file that cannot be used: names file, key and reason."""

    exit_code = 2

    def __init__(self, key: str, reason: str, file: str | None = None) -> None:
        self.key, self.reason, self.file = key, reason, file
        super().__init__(self._text())

    def _text(self) -> str:
        where = f"{_one_line(self.file)}: " if self.file else ""
        return f"{where}{_one_line(self.key)}: {_one_line(self.reason)}"

    def in_file(self, file: str) -> ScenarioError:
        return ScenarioError(self.key, self.reason, file)


def _one_line(text: str) -> str:
    """User text inside a one-line error: newlines and other control characters escaped."""
    return text if text.isprintable() else repr(text)[1:-1]
