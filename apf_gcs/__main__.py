import sys

from apf_gcs.tools.cli import main

sys.exit(main())
