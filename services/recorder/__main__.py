"""`python -m services.recorder --vehicle v1 [--out FILE] [--params recorder.toml] [--viz-hz HZ] [--name NAME]`: record
`fleet/**` to MCAP until SIGINT/SIGTERM."""

from pathlib import Path

from common import keys
from common.runner import common_args, run
from services.recorder.service import RecorderServiceParams, build

parser = common_args("recorder")
parser.add_argument("--out", type=Path, help="MCAP file to write (default recordings/<UTC time>.mcap)")
parser.add_argument("--descriptor", type=Path, help="deployment descriptor of the run (stored as metadata)")
parser.add_argument("--viz-hz", type=float, default=None,
                    help="Foxglove viz messages per vehicle and topic, at most, in [0, 100] (0: none); overrides "
                         "viz_rate_hz in --params (default 10)")
parser.add_argument("--name", default="recorder",
                    help="liveliness name, fleet/{vehicle}/alive/{NAME} (default recorder): each recorder of one "
                         "vehicle needs its own, e.g. vehicle_recorder on the vehicle beside the edge's recorder")

# The name is the token the launcher waits for, so it is known before run() parses the rest.
name = parser.parse_known_args()[0].name
try:
    keys.check_id(name, "--name")
except ValueError as exc:
    parser.error(str(exc))
raise SystemExit(run(name, build, parser=parser, params=RecorderServiceParams))
