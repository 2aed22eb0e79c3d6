"""``python -m usv_verify.cli``."""

import sys

from usv_verify.cli import main

sys.exit(main())
