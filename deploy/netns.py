"""Network namespaces for a vehicle, a link and an edge host on one machine (the fault tests).

Three namespaces on two veth pairs, every address inside them; nothing is added to the
machine's own namespace, so its network is never touched:

    vehicle  10.77.1.1 ---veth--- 10.77.1.2  link  10.77.2.2 ---veth--- 10.77.2.1  edge

The link namespace has no forwarding between its two interfaces: the only way from the vehicle to
the edge is a process in it, the link proxy (deploy/link_proxy.py). Needs root (CAP_NET_ADMIN)
and `ip`; `unavailable()` says why not, for a clear skip.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import uuid
from dataclasses import dataclass, field

VEHICLE_ADDR, LINK_VEHICLE_ADDR = "10.77.1.1", "10.77.1.2"
EDGE_ADDR, LINK_EDGE_ADDR = "10.77.2.1", "10.77.2.2"


def _ip(*args: str) -> None:
    done = subprocess.run(["ip", *args], capture_output=True, text=True, timeout=10)
    if done.returncode != 0:
        raise RuntimeError(f"ip {' '.join(args)}: {done.stderr.strip()}")


def unavailable() -> str:
    """Why namespaces cannot be made here ("" when they can): tried, not guessed."""
    if shutil.which("ip") is None:
        return "no `ip` command (iproute2)"
    if os.geteuid() != 0:
        return "network namespaces need root"
    probe = f"sst-probe-{uuid.uuid4().hex[:8]}"
    try:
        _ip("netns", "add", probe)
    except (RuntimeError, OSError, subprocess.TimeoutExpired) as exc:
        return f"cannot create a network namespace: {exc}"
    subprocess.run(["ip", "netns", "del", probe], capture_output=True, timeout=10)
    return ""


@dataclass
class SiteNamespaces:
    """The three namespaces; `create()` builds them, `destroy()` removes them (their veths go with them)."""

    tag: str = field(default_factory=lambda: uuid.uuid4().hex[:6])
    created: list[str] = field(default_factory=list)

    @property
    def vehicle(self) -> str:
        return f"sst-veh-{self.tag}"

    @property
    def link(self) -> str:
        return f"sst-lnk-{self.tag}"

    @property
    def edge(self) -> str:
        return f"sst-edg-{self.tag}"

    def create(self) -> "SiteNamespaces":
        try:
            for ns in (self.vehicle, self.link, self.edge):
                _ip("netns", "add", ns)
                self.created.append(ns)
                _ip("-n", ns, "link", "set", "lo", "up")
            # Each pair is made inside its namespaces: no interface ever exists in the machine's own.
            self._pair(self.vehicle, "veh0", VEHICLE_ADDR, self.link, "lnkv", LINK_VEHICLE_ADDR)
            self._pair(self.edge, "edg0", EDGE_ADDR, self.link, "lnke", LINK_EDGE_ADDR)
        except BaseException:
            self.destroy()
            raise
        return self

    @staticmethod
    def _pair(ns_a: str, if_a: str, addr_a: str, ns_b: str, if_b: str, addr_b: str) -> None:
        _ip("-n", ns_a, "link", "add", if_a, "type", "veth", "peer", "name", if_b, "netns", ns_b)
        for ns, ifname, addr in ((ns_a, if_a, addr_a), (ns_b, if_b, addr_b)):
            _ip("-n", ns, "addr", "add", f"{addr}/24", "dev", ifname)
            _ip("-n", ns, "link", "set", ifname, "up")

    def exec_prefix(self, ns: str) -> list[str]:
        """Prepend to a command line to run it in namespace `ns`."""
        return ["ip", "netns", "exec", ns]

    def destroy(self) -> None:
        for ns in reversed(self.created):
            subprocess.run(["ip", "netns", "del", ns], capture_output=True, timeout=10)
        self.created.clear()

    def __enter__(self) -> "SiteNamespaces":
        return self.create()

    def __exit__(self, *exc) -> None:
        self.destroy()
