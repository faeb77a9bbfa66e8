"""What the phyphox reader and writer share: the CSV dialects and the reader's error and warning."""
from __future__ import annotations

from dataclasses import dataclass

__all__ = ["PhyphoxFormatError", "PhyphoxWarning", "DIALECTS"]


class PhyphoxFormatError(ValueError):
    """A phyphox export that cannot be read; the message names the file and the problem."""


class PhyphoxWarning(UserWarning):
    """A problem in an export that does not stop it being read (a broken ``Location.csv``)."""


@dataclass(frozen=True)
class _Dialect:
    sep: str
    decimal: str


#: The five CSV dialects phyphox offers, by the names ``write_phyphox`` takes.
DIALECTS: dict[str, _Dialect] = {
    "comma": _Dialect(",", "."),
    "tab": _Dialect("\t", "."),
    "semicolon": _Dialect(";", "."),
    "tab-decimal-comma": _Dialect("\t", ","),
    "semicolon-decimal-comma": _Dialect(";", ","),
}
