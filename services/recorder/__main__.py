"""`python -m services.recorder --vehicle v1 [--out FILE]`: record `fleet/**` to MCAP until SIGINT/SIGTERM."""

from pathlib import Path

from common.runner import common_args, run
from services.recorder.service import build

parser = common_args("recorder")
parser.add_argument("--out", type=Path, help="MCAP file to write (default recordings/<UTC time>.mcap)")
parser.add_argument("--descriptor", type=Path, help="deployment descriptor of the run (stored as metadata)")
parser.add_argument("--chunk-kib", type=int, default=256, help="zstd chunk size in KiB (bounds the loss on SIGKILL)")
parser.add_argument("--rotate-mib", type=float, default=0.0,
                    help="start the next file (<stem>-001.mcap, ...) once a file holds this many MiB (0: never)")
parser.add_argument("--rotate-s", type=float, default=0.0,
                    help="start the next file once a file spans this many seconds of log time (0: never)")
parser.add_argument("--viz-rate-hz", type=float, default=10.0,
                    help="Foxglove viz topics (viz/{vehicle}/scene, .../sdf) per vehicle and topic, at most (0: none)")

raise SystemExit(run("recorder", build, parser=parser))
