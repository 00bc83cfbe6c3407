"""`steerstack`: subcommand dispatch, missing tools, and the schemas export."""

from __future__ import annotations

import json

from common import keys, schemas
from deploy import cli


def test_schemas_writes_one_inline_schema_per_message_and_the_key_table(tmp_path, capsys):
    assert cli.main(["schemas", "--out", str(tmp_path / "out")]) == 0
    out = tmp_path / "out"
    for name in schemas.MESSAGE_TYPES:
        schema = json.loads((out / f"{name}.json").read_text())
        assert "$ref" not in schema  # the root object is inline (Foxglove)
        assert schema["type"] == "object"
        assert schema["title"] == name
        assert "header" in schema["properties"] or name.endswith(("Request", "Reply"))
    table = (out / "keys.md").read_text()
    for t in keys.TOPICS:
        row = f"| `fleet/{{vehicle}}/{t.service}/{t.topic}` | {t.schema} | {t.publisher} | {t.rate} | {t.kind} |"
        assert row in table
    assert "fleet/{vehicle}/alive/{service}" in table
    assert sorted(p.name for p in out.iterdir()) == sorted([f"{n}.json" for n in schemas.MESSAGE_TYPES] + ["keys.md"])


def test_a_tool_whose_module_is_missing_says_so(monkeypatch, capsys):
    monkeypatch.setitem(cli.COMMANDS, "evaluate", cli.Command("benchmarks.not_written_yet", "x"))
    assert cli.main(["evaluate", "--seeds", "3"]) == 2
    assert "steerstack evaluate is not available: module benchmarks.not_written_yet missing" in capsys.readouterr().err


def test_an_unknown_service_says_so(capsys):
    assert cli.main(["service", "no_such_service", "--vehicle", "a"]) == 2
    assert "module services.no_such_service.__main__ missing" in capsys.readouterr().err


def test_launch_with_an_unknown_descriptor_fails_with_the_known_ones(capsys):
    assert cli.main(["launch", "no_such_descriptor"]) == 2
    assert "default, fleet" in capsys.readouterr().err


def test_committed_wire_docs_match_the_code(tmp_path):
    # docs/wire is what the README links; regenerate with `steerstack schemas --out docs/wire`.
    from pathlib import Path

    committed = Path(__file__).resolve().parents[2] / "docs" / "wire"
    assert cli.main(["schemas", "--out", str(tmp_path)]) == 0
    fresh = {p.name: p.read_text() for p in tmp_path.iterdir()}
    assert {p.name: p.read_text() for p in committed.iterdir()} == fresh


def test_log_lines_from_many_threads_never_share_a_line(capsys):
    import json
    import threading

    from common import logs

    log = logs.get("t")

    def spam(i: int) -> None:
        for k in range(200):
            log.error("tick", thread=i, k=k)  # error: whatever level the test process was configured at

    threads = [threading.Thread(target=spam, args=(i,)) for i in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    lines = [line for line in capsys.readouterr().err.splitlines() if line.startswith("{")]
    assert len(lines) == 800 and all(json.loads(line)["event"] == "tick" for line in lines)
