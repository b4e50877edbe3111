import sys

from mca_server.cli import main

sys.exit(main())
