import sys

from sim_bridge.main import main

sys.exit(main())
