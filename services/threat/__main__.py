"""`python -m services.threat --vehicle v1 --scenario NAME [--connect tcp/127.0.0.1:7447]`."""

from common.runner import common_args, run
from services.threat.service import add_args, build

raise SystemExit(run("threat", build, parser=add_args(common_args("threat"))))
