"""``python -m shared.cli`` is the ``mimic`` command."""

import sys

from shared.cli import main

sys.exit(main())
