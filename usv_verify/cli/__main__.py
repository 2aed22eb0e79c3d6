"""``python -m usv_verify.cli``."""

from usv_verify.cli import entry

entry()
