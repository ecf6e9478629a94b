import sys

from auxdistill.tables.cli import main

sys.exit(main())
