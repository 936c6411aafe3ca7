"""``python -m drake_bpo.cli``: the ``drake-bpo`` command."""

import sys

from drake_bpo.cli import main

sys.exit(main())
