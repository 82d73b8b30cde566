"""``python -m kickopt``."""

from ._cli import console

console()
