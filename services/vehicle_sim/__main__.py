"""`python -m services.vehicle_sim --vehicle amr1 --scenario warehouse_aisle [--seed 0] [--rate-hz 50]`."""

from common.runner import run
from services.vehicle_sim.service import NAME, build, parser

raise SystemExit(run(NAME, build, parser=parser()))
