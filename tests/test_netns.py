"""Across hosts, emulated with network namespaces (root only): a mesh of routers, one per
host, the world on one host and agents spread over all three."""

import os

import pytest
from netns import Hosts, leftovers

from conftest import read_summary, require, wait_for, zswarm

pytestmark = pytest.mark.integration


@pytest.fixture(autouse=True)
def _hosts_possible():
    """Namespaces, veth pairs and iptables rules: root and iproute2/iptables (.ci/run installs them)."""
    require("network namespaces as hosts", tools=("ip", "iptables"), root=True)


def test_router_mesh_across_three_hosts(tmp_path):
    sc_path = tmp_path / "scenario.json"
    res = zswarm("scenario", "-n", 5, "--duration", 5, "--hover", 1, "--no-record", "--run", "mesh1", "-o", sc_path)
    assert res.returncode == 0, res.stderr
    tag = f"m{os.getpid() % 10000}"
    hosts = Hosts(["h1", "h2", "h3"], tag=tag, net=71)
    with hosts:
        ep = {h: f"tcp/{hosts.ip[h]}:7447" for h in hosts.names}
        # one router per host: h2 and h3 link to h1 (h2 ↔ h3 only through h1)
        hosts.run("h1", ["router", "--listen", ep["h1"]], tmp_path / "router-h1.log")
        hosts.run("h2", ["router", "--listen", ep["h2"], "--connect", ep["h1"]], tmp_path / "router-h2.log")
        hosts.run("h3", ["router", "--listen", ep["h3"], "--connect", ep["h1"]], tmp_path / "router-h3.log")
        # each host's processes connect to their own router only; agents need no scenario
        agents = []
        for i, h in enumerate(["h2", "h3", "h2", "h3", "h1"]):
            env = {"ZSWARM_CONNECT": ep[h], "ZSWARM_RUN": "mesh1", "ZSWARM_AGENT_ID": str(i)}
            agents.append(hosts.run(h, ["agent"], tmp_path / f"agent-{i}.log", env))
        out = tmp_path / "run"
        world = hosts.run(
            "h1", ["world", "--scenario", str(sc_path), "--connect", ep["h1"], "--out", str(out)], tmp_path / "world.log"
        )
        assert world.wait(timeout=240) == 0, (tmp_path / "world.log").read_text()[-3000:]
        for a in agents:
            assert a.wait(timeout=30) == 0
        s = read_summary(out)
        assert s["complete"] and s["silent_agent_ticks"] == 0 and s["late_ticks"] == 0
        assert s["radio_delivered"] > 0  # the medium (in the world, on h1) heard agents of h2 and h3
        for i in range(5):
            assert "asking the world of run mesh1" in (tmp_path / f"agent-{i}.log").read_text()
    assert wait_for(lambda: leftovers(tag) == [], 10), leftovers(tag)


def _entrypoints(dockerfile) -> dict[str, list[str]]:
    """ENTRYPOINT of each stage of compose/Dockerfile (what a service's command follows)."""
    import json as _json

    out, stage = {}, None
    for line in dockerfile.read_text().splitlines():
        if line.startswith("FROM "):
            stage = line.split(" AS ")[-1].strip() if " AS " in line else None
        elif line.startswith("ENTRYPOINT ") and stage:
            out[stage] = _json.loads(line[len("ENTRYPOINT ") :])
    return out


def _service_command(svc: dict, entrypoints: dict, paths: dict) -> list[str]:
    """The zswarm arguments a compose service runs, its container paths mapped to ``paths``."""
    cmd = list(svc.get("entrypoint") or entrypoints[svc["build"]["target"]]) + list(svc.get("command") or [])
    for k, v in paths.items():
        cmd = [c.replace(k, v) for c in cmd]
    # "zswarm X ..." or "python -m zswarm.agent ...": both are `zswarm` subcommands here
    if cmd[:3] == ["python", "-m", "zswarm.agent"]:
        return ["agent", *cmd[3:]]
    assert cmd[0] == "zswarm", cmd
    return cmd[1:]


def test_the_compose_file_as_hosts_a_cut_agent_is_landed_and_rejoins(tmp_path):
    """Each service of a generated compose file in its own namespace, with its command and
    environment and its name resolvable (as compose lays the network out); one agent's
    traffic dropped by iptables: the world's failsafe hovers, then lands its UAV; the rule
    removed, the agent comes back and flies again."""
    import csv
    import json as _json
    import time

    import yaml

    from conftest import ROOT_DIR

    res = zswarm(
        "compose", "-n", 3, "--pace", "realtime", "--duration", 60, "--hover", 2, "--no-record", "--run", "cut1",
        "-o", tmp_path / "compose.yaml", cwd=ROOT_DIR,
    )  # fmt: skip
    assert res.returncode == 0, res.stderr
    doc = yaml.safe_load((tmp_path / "compose.yaml").read_text())
    entry = _entrypoints(ROOT_DIR / "compose" / "Dockerfile")
    services = {k: v for k, v in doc["services"].items() if k != "report"}
    runs = tmp_path / "runs"
    paths = {"/etc/zswarm/scenario.json": str(tmp_path / "scenario.json"), "/runs": str(runs)}
    tag = f"c{os.getpid() % 10000}"
    hosts = Hosts(list(services), tag=tag, net=72)
    timings = {}
    with hosts:
        for name in ["router", "world", *[s for s in services if s.startswith("agent-")]]:
            svc = services[name]
            hosts.run(name, _service_command(svc, entry, paths), tmp_path / f"{name}.log", svc.get("environment", {}))
        metrics = runs / "cut1" / "metrics.csv"

        def rows():
            if not metrics.exists():
                return []
            with open(metrics) as f:
                return list(csv.DictReader(f))

        def events_since(t0):
            return [(float(r["t"]), r["events"]) for r in rows() if float(r["t"]) >= t0 and r["events"]]

        assert wait_for(lambda: any(r["phase"] == "flock" for r in rows()), 120), (tmp_path / "world.log").read_text()[-2000:]
        time.sleep(3.0)
        t_cut = float(rows()[-1]["t"])
        for chain, flag in (("INPUT", "-i"), ("OUTPUT", "-o")):
            hosts.exec("agent-1", "iptables", "-I", chain, "!", flag, "lo", "-j", "DROP")
        assert wait_for(lambda: any("failsafe_land:agent 1" in e for _, e in events_since(t_cut)), 40)
        hover = min(t for t, e in events_since(t_cut) if "failsafe_hover:agent 1" in e)
        land = min(t for t, e in events_since(t_cut) if "failsafe_land:agent 1" in e)
        t_heal = float(rows()[-1]["t"])
        hosts.exec("agent-1", "iptables", "-F", "INPUT")
        hosts.exec("agent-1", "iptables", "-F", "OUTPUT")
        assert wait_for(lambda: any("agent_resumed:agent 1" in e for _, e in events_since(t_heal)), 60)
        back = min(t for t, e in events_since(t_heal) if "agent_resumed:agent 1" in e)
        timings = {"detect_s": round(hover - t_cut, 2), "land_s": round(land - t_cut, 2), "rejoin_s": round(back - t_heal, 2)}
        (tmp_path / "timings.json").write_text(_json.dumps(timings))
        print("cut and rejoin (sim s, real time):", timings)
    # reference_timeout 1 s and a tick or two here; measured from the last row seen at the cut, which
    # trails the world on a loaded machine: generous (the failsafe's own timing is test_world_core's)
    assert timings["detect_s"] <= 10.0
    assert timings["rejoin_s"] <= 60.0
    assert wait_for(lambda: leftovers(tag) == [], 10), leftovers(tag)


def test_direct_radio_across_hosts_with_30_percent_loss_on_one_link(tmp_path):
    """comms = direct: agents publish their radio packets to each other over Zenoh (best
    effort, on a UDP link of their own), no medium in the world; iptables' statistic
    match drops 30 % of the UDP packets reaching agent 1. The delivery ratio into agent 1
    is measured from the agents' own counts."""
    import json as _json

    sc_path = tmp_path / "scenario.json"
    res = zswarm(
        "scenario", "-n", 4, "--pace", "realtime", "--duration", 30, "--hover", 2, "--no-record",
        "--set", "comms=direct", "--run", "direct1", "-o", sc_path,
    )  # fmt: skip
    assert res.returncode == 0, res.stderr
    tag = f"d{os.getpid() % 10000}"
    names = ["router", "world", "agent-0", "agent-1", "agent-2", "agent-3"]
    hosts = Hosts(names, tag=tag, net=73)
    with hosts:
        hosts.run("router", ["router", "--listen", "tcp/0.0.0.0:7447", "--listen", "udp/0.0.0.0:7448"], tmp_path / "router.log")
        env = {"ZSWARM_CONNECT": "tcp/router:7447", "ZSWARM_RUN": "direct1", "ZSWARM_RADIO_CONNECT": "udp/router:7448"}
        for i in range(4):
            args = ["agent", "--record", str(tmp_path / f"agent-{i}.record.json")]
            hosts.run(f"agent-{i}", args, tmp_path / f"agent-{i}.log", {**env, "ZSWARM_AGENT_ID": str(i)})
        out = tmp_path / "run"
        world = hosts.run("world", ["world", "--scenario", str(sc_path), "--out", str(out)], tmp_path / "world.log", env)
        # the lossy link: 30 % of the UDP packets into agent 1's host are dropped, from the
        # take-off on (a link that degrades in flight). Dropped from the start, it also lost
        # the Zenoh declarations that tell the peers agent 1 subscribes: over a UDP-only
        # session some peers then never sent it anything (a ratio of 0.19 once in CI)
        metrics = out / "metrics.csv"
        assert wait_for(lambda: metrics.exists() and len(metrics.read_text().splitlines()) > 2, 120)
        hosts.exec("agent-1", "iptables", "-A", "INPUT", "-p", "udp", "-m", "statistic", "--mode", "random",
                   "--probability", "0.3", "-j", "DROP")  # fmt: skip
        assert world.wait(timeout=240) == 0, (tmp_path / "world.log").read_text()[-3000:]
        for p in hosts.procs[1:-1]:
            p.wait(timeout=30)
    s = _json.loads((out / "summary.json").read_text())
    assert s["complete"] and s["radio_sent"] == 0  # nothing went through the world's medium
    heard, sent = {}, {}  # from each agent's exit record
    for i in range(4):
        rec = _json.loads((tmp_path / f"agent-{i}.record.json").read_text())
        heard[i], sent[i] = rec["radio_heard"], rec["radio_sent"]
    ratio_into_1 = sum(heard[1].get(str(j), 0) for j in (0, 2, 3)) / sum(sent[j] for j in (0, 2, 3))
    # links between healthy hosts; agent 1's own packets are not among them: its host also
    # loses 30 % of the Zenoh declarations that tell it who subscribes, so over a UDP-only
    # session it may never learn of a peer and send it nothing (seen here once in CI)
    ratio_healthy = [heard[i].get(str(j), 0) / sent[j] for i in (0, 2, 3) for j in (0, 2, 3) if j != i]
    ratio_from_1 = [heard[i].get("1", 0) / sent[1] for i in (0, 2, 3)]
    (tmp_path / "direct.json").write_text(
        _json.dumps({"into_agent_1": ratio_into_1, "healthy": ratio_healthy, "from_agent_1": ratio_from_1})
    )
    print(
        f"direct radio delivery ratio into agent 1: {ratio_into_1:.3f}; between the others: "
        f"{min(ratio_healthy):.3f}-{max(ratio_healthy):.3f}; from agent 1: {', '.join(f'{r:.3f}' for r in ratio_from_1)}"
    )
    assert min(sent.values()) >= 25  # about one packet a second each, for ~30 s
    # ~80 packets into agent 1: were the loss only on the radio packets, the binomial σ of
    # the ratio would be ≈ 0.05 (0.7 ± 0.15). It also hits Zenoh's own traffic on that host,
    # and now and then agent 1's UDP session stalls for a while: 0.32 once here, with agent
    # 1's own packets reaching only 53 % of its peers in the same run. The bounds hold what
    # the emulation must show: the lossy link loses, it still delivers, healthy links do not
    assert 0.2 < ratio_into_1 < 0.88
    assert min(ratio_healthy) > 0.9
    assert wait_for(lambda: leftovers(tag) == [], 10), leftovers(tag)
