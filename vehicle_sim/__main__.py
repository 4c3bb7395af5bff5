import sys

from vehicle_sim.cli import main

sys.exit(main())
