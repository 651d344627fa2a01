"""``python -m torchlatent.cli``: the ``torchlatent`` command."""

import sys

from torchlatent.cli.command import main

sys.exit(main())
