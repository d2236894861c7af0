"""User-facing errors: each says what is wrong, where, and how to fix it.

The CLI prints these as one line and exits non-zero, without a traceback. Anything else that escapes is
a bug in spvtp-bench and keeps its traceback.
"""

from __future__ import annotations


class SpvtpError(ValueError):
    """An input problem the user can fix.

    Args:
        what: what is wrong, in one sentence.
        where: the file, episode key or sample id concerned (optional).
        fix: how to fix it (optional).
    """

    exit_code = 2

    def __init__(self, what: str, where: str | None = None, fix: str | None = None) -> None:
        self.what = what
        self.where = where
        self.fix = fix
        super().__init__(self.one_line())

    def one_line(self) -> str:
        parts = []
        if self.where:
            parts.append(f"{self.where}: ")
        parts.append(self.what)
        if self.fix:
            parts.append(f" (fix: {self.fix})")
        return "".join(parts)


class DataError(SpvtpError):
    """A problem with an EgoSPT data root, an episode or its annotations."""


class ManifestError(SpvtpError):
    """A split manifest that is missing, altered or inconsistent."""


class ConfigError(SpvtpError):
    """An option or parameter outside its allowed range."""


class SubmissionError(SpvtpError):
    """A predictions file or ground-truth bundle that breaks the contract."""


class OutputError(SpvtpError):
    """An output path that cannot be written: a read-only folder, or a folder path that runs through a file."""


class PredictorError(SpvtpError):
    """A predictor that raised, or broke the Predictor protocol, while the harness ran it."""
