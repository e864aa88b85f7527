"""``python -m sonarsift``: the same as the ``sonarsift`` command."""

import sys

from .cli import main

sys.exit(main())
