"""Deployment files: the generated compose file validates against the compose-spec schema
and names only services, volumes and configs it defines; the committed one is what the
generator writes; the Dockerfile passes hadolint. (Containers cannot run on this machine:
the files and the commands in them are what is tested.)"""

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from conftest import ROOT_DIR, zswarm

pytestmark = pytest.mark.integration

ROOT = Path(__file__).resolve().parent.parent


def _generate(out: Path, *args) -> dict:
    res = zswarm("compose", *args, "-o", out, cwd=ROOT)
    assert res.returncode == 0, res.stderr
    return yaml.safe_load(out.read_text())


def test_compose_file_validates_and_is_self_consistent(tmp_path):
    out = tmp_path / "compose.yaml"
    doc = _generate(out, "-n", 4, "--sensing", "uvdar", "--run", "cmp1", "--set", "uvdar.max_range=12")
    res = subprocess.run(
        [sys.executable, "-m", "check_jsonschema", "--builtin-schema", "vendor.compose-spec", str(out)],
        capture_output=True,
        text=True,
    )
    assert res.returncode == 0, res.stdout + res.stderr
    services = doc["services"]
    assert set(services) == {"router", "world", "report", *(f"agent-{i}" for i in range(4))}
    for name, svc in services.items():
        for dep in svc.get("depends_on", {}):
            assert dep in services, (name, dep)
        for vol in svc.get("volumes", []):
            assert vol.split(":")[0] in doc["volumes"], (name, vol)
        for cfg in svc.get("configs", []):
            assert cfg["source"] in doc["configs"]
        assert "restart" in svc and "restart_policy" in svc["deploy"]
    for i in range(4):
        a = services[f"agent-{i}"]
        assert a["environment"] == {"ZSWARM_RUN": "cmp1", "ZSWARM_CONNECT": "tcp/router:7447", "ZSWARM_AGENT_ID": str(i)}
        assert a["depends_on"] == {"router": {"condition": "service_healthy"}}
        assert a["build"]["target"] == "agent" and a["hostname"] == f"agent-{i}"
    assert services["world"]["environment"]["ZSWARM_RUN"] == "cmp1"
    assert services["report"]["depends_on"] == {"world": {"condition": "service_completed_successfully"}}
    # the world's config is the resolved scenario, with the run id and the flags given
    sc = json.loads((tmp_path / "scenario.json").read_text())
    assert sc["run_id"] == "cmp1" and sc["agents"] == 4 and sc["sensing"] == "uvdar" and sc["uvdar"]["max_range"] == 12
    # the build context is the repository, seen from the file
    assert (tmp_path / services["world"]["build"]["context"] / "compose" / "Dockerfile").exists()


def test_the_committed_compose_file_is_what_the_generator_writes(tmp_path):
    committed = ROOT / "compose" / "compose.yaml"
    out = tmp_path / "compose.yaml"
    res = zswarm("compose", "-n", 9, "--run", "desert9", "-o", out, "--context", "..", cwd=ROOT)
    assert res.returncode == 0, res.stderr
    assert out.read_text() == committed.read_text()
    assert (tmp_path / "scenario.json").read_text() == (ROOT / "compose" / "scenario.json").read_text()


def test_compose_refuses_launcher_faults_and_bad_input(tmp_path):
    res = zswarm("compose", "-n", 3, "--fault", "t=5 kill agent=1", "-o", tmp_path / "c.yaml")
    assert res.returncode == 2 and "need zswarm run" in res.stderr
    res = zswarm("compose", "-n", 0, "-o", tmp_path / "c.yaml")
    assert res.returncode == 2 and len(res.stderr.strip().splitlines()) == 1


def test_dockerfile_passes_hadolint():
    res = subprocess.run(["hadolint", str(ROOT / "compose" / "Dockerfile")], capture_output=True, text=True)
    assert res.returncode == 0, res.stdout + res.stderr


def test_kube_manifests_validate_and_name_agents_by_pod_ordinal(tmp_path):
    from zswarm.wire.session import agent_id_from_hostname

    res = zswarm("kube", "-n", 100, "--run", "kube100", "-o", tmp_path / "kube")
    assert res.returncode == 0, res.stderr
    files = sorted((tmp_path / "kube").glob("*.yaml"))
    assert [f.name for f in files] == ["00-scenario.yaml", "10-router.yaml", "20-world.yaml", "30-agents.yaml"]
    val = subprocess.run(
        [sys.executable, "-m", "kubernetes_validate", "--strict", *map(str, files)], capture_output=True, text=True
    )
    assert val.returncode == 0, val.stdout + val.stderr
    docs = [d for f in files for d in yaml.safe_load_all(f.read_text())]
    kinds = {(d["kind"], d["metadata"]["name"]) for d in docs}
    assert kinds == {
        ("ConfigMap", "zswarm-scenario"),
        ("Deployment", "zswarm-router"),
        ("Service", "zswarm-router"),
        ("Job", "zswarm-world"),
        ("Service", "agent"),
        ("StatefulSet", "agent"),
    }
    sts = next(d for d in docs if d["kind"] == "StatefulSet")
    assert sts["spec"]["replicas"] == 100 and sts["spec"]["serviceName"] == "agent"
    # a StatefulSet names its pods <name>-<ordinal>: pod agent-7 flies UAV 7
    assert agent_id_from_hostname(f"{sts['metadata']['name']}-7") == 7
    sc = json.loads(next(d for d in docs if d["kind"] == "ConfigMap")["data"]["scenario.json"])
    assert sc["agents"] == 100 and sc["run_id"] == "kube100"
    # the committed example is what the generator writes
    for f in files:
        assert f.read_text() == (ROOT / "compose" / "kube" / f.name).read_text(), f.name


def test_the_stock_zenohd_config_routes_as_zswarm_router_does(tmp_path):
    """compose/zenohd.json5 loaded into a Zenoh router session (what zenohd would load),
    on a free port here: a client's put reaches another client through it."""
    import json as _json
    import queue

    import zenoh

    from zswarm.launch.processes import free_port
    from zswarm.wire.session import LEASE_MS, open_client

    conf = zenoh.Config.from_file(str(ROOT / "compose" / "zenohd.json5"))
    assert _json.loads(conf.get_json("transport/link/tx/lease")) == LEASE_MS
    assert _json.loads(conf.get_json("scouting/multicast/enabled")) is False
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    conf.insert_json5("listen/endpoints", _json.dumps([endpoint]))
    got: queue.Queue = queue.Queue()
    with zenoh.open(conf), open_client(endpoint) as a, open_client(endpoint) as b:
        sub = b.declare_subscriber("zswarm/t/ping", lambda s: got.put(s.payload.to_bytes()))
        deadline = 0
        while got.empty() and deadline < 50:
            a.put("zswarm/t/ping", b"hello")
            deadline += 1
            try:
                assert got.get(timeout=0.1) == b"hello"
                break
            except queue.Empty:
                continue
        sub.undeclare()
        assert deadline < 50


def test_the_dockerfile_copies_every_package_folder():
    import tomllib

    mapping = tomllib.loads((ROOT_DIR / "pyproject.toml").read_text())["tool"]["setuptools"]["package-dir"]
    copied = set(re.findall(r"^COPY (\S+) \1$", (ROOT_DIR / "compose" / "Dockerfile").read_text(), re.M))
    assert copied == set(mapping.values())
