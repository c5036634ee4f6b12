"""Network namespaces as hosts, for tests: a bridge in the root namespace and one veth
pair per "host", addresses of our own subnet only, every namespace, link and rule removed
at the end even when the test fails."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path


def sh(*cmd: str, check: bool = True) -> subprocess.CompletedProcess:
    return subprocess.run(list(cmd), capture_output=True, text=True, check=check)


class Hosts:
    """``Hosts(["world", "a1", "a2"])``: namespaces ``zs<tag>-<name>`` on 10.213.<net>.0/24,
    host k at 10.213.<net>.<k + 1>; each resolves the others' names (``/etc/netns``)."""

    def __init__(self, names: list[str], tag: str | None = None, net: int = 77):
        self.tag = tag or str(os.getpid() % 100000)
        self.net = net
        self.names = names
        self.bridge = f"zsb{self.tag}"[:15]
        self.ns = {n: f"zs{self.tag}-{n}" for n in names}
        self.ip = {n: f"10.213.{net}.{k + 1}" for k, n in enumerate(names)}
        self.procs: list[subprocess.Popen] = []

    def __enter__(self) -> Hosts:
        try:
            sh("ip", "link", "add", self.bridge, "type", "bridge")
            sh("ip", "link", "set", self.bridge, "up")
            hosts_file = "127.0.0.1 localhost\n" + "".join(f"{ip} {n}\n" for n, ip in self.ip.items())
            for k, (name, ns) in enumerate(self.ns.items()):
                sh("ip", "netns", "add", ns)
                outer, inner = f"zv{self.tag}{k}o"[:15], f"zv{self.tag}{k}i"[:15]
                sh("ip", "link", "add", outer, "type", "veth", "peer", "name", inner)
                sh("ip", "link", "set", outer, "master", self.bridge)
                sh("ip", "link", "set", outer, "up")
                sh("ip", "link", "set", inner, "netns", ns)
                sh("ip", "-n", ns, "addr", "add", f"{self.ip[name]}/24", "dev", inner)
                sh("ip", "-n", ns, "link", "set", inner, "up")
                sh("ip", "-n", ns, "link", "set", "lo", "up")
                d = Path("/etc/netns") / ns
                d.mkdir(parents=True, exist_ok=True)
                (d / "hosts").write_text(hosts_file)
        except Exception:
            self.__exit__(None, None, None)
            raise
        return self

    def run(self, host: str, args: list[str], log: Path, env: dict | None = None) -> subprocess.Popen:
        """Start ``python -m zswarm.cli.main ARGS`` inside ``host``'s namespace."""
        cmd = ["ip", "netns", "exec", self.ns[host], sys.executable, "-m", "zswarm.cli.main", *args]
        p = subprocess.Popen(cmd, env={**os.environ, **(env or {})}, stdout=open(log, "w"), stderr=subprocess.STDOUT)
        self.procs.append(p)
        return p

    def exec(self, host: str, *cmd: str, check: bool = True) -> subprocess.CompletedProcess:
        return sh("ip", "netns", "exec", self.ns[host], *cmd, check=check)

    def __exit__(self, *exc) -> None:
        for p in self.procs:
            if p.poll() is None:
                p.terminate()
        for p in self.procs:
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
        for ns in self.ns.values():
            sh("ip", "netns", "del", ns, check=False)  # its veth end and its rules go with it
            d = Path("/etc/netns") / ns
            if (d / "hosts").exists():
                (d / "hosts").unlink()
            if d.exists():
                d.rmdir()
        sh("ip", "link", "del", self.bridge, check=False)


def leftovers(tag: str) -> list[str]:
    """Namespaces or links of ours still present (a test asserts there are none)."""
    ns = sh("ip", "netns", "list", check=False).stdout
    links = sh("ip", "-o", "link", "show", check=False).stdout
    return [line for line in (ns + links).splitlines() if f"zs{tag}" in line or f"zsb{tag}" in line or f"zv{tag}" in line]
