"""``python -m drake_manifold.cli``: the ``drake-manifold`` command."""

import sys

from drake_manifold.cli.main import main

sys.exit(main())
