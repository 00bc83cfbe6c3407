"""`python -m services.mission_manager.transitions [--write | --check]`: the FSM's table, rendered.

Prints the declared transition table (core/transitions.py) as Markdown, or
writes it into this service's README between the markers, or checks that the
README's copy is current (a unit test runs the check).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from services.mission_manager.core.transitions import ROWS

README = Path(__file__).resolve().parent / "README.md"
BEGIN = "<!-- transitions: begin (python -m services.mission_manager.transitions --write) -->"
END = "<!-- transitions: end -->"
def render() -> str:
    lines = ["| transition | from | on | to | when |", "|---|---|---|---|---|"]
    for t in ROWS:
        sources = ", ".join(f"`{s}`" for s in t.sources)
        lines.append(f"| `{t.name}` | {sources} | {t.event} | `{t.target}` | {t.when} |")
    return "\n".join(lines)


def rendered_readme(text: str) -> str:
    """`text` with the table between the markers replaced by `render()`; ValueError without the markers."""
    if BEGIN not in text or END not in text:
        raise ValueError(f"the README has no {BEGIN!r} ... {END!r} block")
    head, rest = text.split(BEGIN, 1)
    _, tail = rest.split(END, 1)
    return f"{head}{BEGIN}\n{render()}\n{END}{tail}"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m services.mission_manager.transitions",
                                description="print the mission FSM's transition table, or write it into the README")
    p.add_argument("--write", action="store_true", help=f"replace the table in {README.name}")
    p.add_argument("--check", action="store_true", help="exit 1 if the README's table differs")
    args = p.parse_args(argv)
    if not (args.write or args.check):
        print(render())
        return 0
    text = README.read_text()
    want = rendered_readme(text)
    if args.check:
        if want != text:
            print(f"{README}: the transition table is out of date; run with --write", file=sys.stderr)
            return 1
        return 0
    README.write_text(want)
    return 0


if __name__ == "__main__":
    sys.exit(main())
