"""``python -m botlab`` is the ``botlab`` command."""

import sys

from botlab.cli import main

sys.exit(main())
