"""``python -m humanpred.cli ...`` runs the ``humanpred`` command."""

import sys

from humanpred.cli.app import main

sys.exit(main())
