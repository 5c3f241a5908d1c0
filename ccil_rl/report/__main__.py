"""``python -m ccil_rl.report [results/] [--readme README.md|none]``."""
import sys

from ccil_rl.report.document import main

sys.exit(main())
