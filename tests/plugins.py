"""A third party's package, installed for one test: a module and a .dist-info with its entry points on sys.path."""

from __future__ import annotations

import sys
import textwrap
from contextlib import contextmanager


@contextmanager
def installed(tmp_path, monkeypatch, module: str, source: str, entry_points_txt: str, registry):
    """Write `module` (its `source`) and a distribution declaring `entry_points_txt`, refresh `registry`, yield
    the module; afterwards forget it again (the registry re-reads the installed distributions)."""
    (tmp_path / f"{module}.py").write_text(textwrap.dedent(source))
    info = tmp_path / f"{module}-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {module.replace('_', '-')}\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text(entry_points_txt)
    monkeypatch.syspath_prepend(str(tmp_path))
    registry.refresh()
    try:
        yield sys.modules.get(module) or __import__(module)
    finally:
        registry.refresh()
        sys.modules.pop(module, None)
