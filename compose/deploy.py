"""Deployment files for a swarm of standing-alone processes (docker compose, Swarm mode, Kubernetes).

:func:`compose` builds the compose document for a resolved scenario: a Zenoh router that
leaves once the run is over, the world, one service per agent, and a report job that
waits for the world's summary. The scenario reaches the world by a bind mount and the run
folder goes to a host folder beside the file (``./runs/<run>``), or to a named volume:
both work the same under ``docker compose`` and ``podman-compose`` (which ignores
top-level ``configs:`` and ``service_completed_successfully``). Health checks read the
heartbeat file each process touches (:mod:`zswarm.heartbeat`): no interpreter per probe.
:func:`kube` gives the same swarm as Kubernetes Jobs that finish. :func:`to_yaml` writes
YAML without a YAML library (the subset needed: mappings, lists, strings, numbers, booleans).
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from zswarm.config import Scenario, ScenarioError
from zswarm.heartbeat import probe_command

ROUTER_PORT = 7447
SCENARIO_IN_CONTAINER = "/etc/zswarm/scenario.json"
#: where the images' processes touch their heartbeat (the Dockerfile sets ZSWARM_HEARTBEAT to it)
HEARTBEAT_IN_CONTAINER = "/tmp/zswarm.heartbeat"
#: how long the report job waits for the world's summary [s]; a lost world ends the wait within seconds
REPORT_WAIT_S = 3600
#: how often compose restarts a world or an agent that exited non-zero (deploy.restart_policy.max_attempts
#: too): a crashed agent comes back; a restarted world that had flown refuses (exit 5), and an agent
#: whose world is lost exits 4, so the restarts of a run that cannot go on stop
RESTARTS = 5
#: the run folder inside the world and report containers
RUNS_IN_CONTAINER = "/runs"

#: resource requests from the scale bench (bench/RESULTS.md, realtime, N = 100, 2-core VM):
#: an agent used ≈ 0.33 CPU-s over ≈ 40 s (≈ 10 mCPU), RSS 46 MB (PSS 20 MB); the world
#: ≈ 10 CPU-s over ≈ 40 s (≈ 0.25 CPU), RSS 380 MB. Requests hold that with margin.
RESOURCES = {
    "agent": {"requests": {"cpu": "25m", "memory": "64Mi"}, "limits": {"memory": "160Mi"}},
    "world": {"requests": {"cpu": "500m", "memory": "512Mi"}, "limits": {"memory": "1Gi"}},
    "router": {"requests": {"cpu": "100m", "memory": "64Mi"}, "limits": {"memory": "256Mi"}},
    "report": {"requests": {"cpu": "250m", "memory": "256Mi"}, "limits": {"memory": "1Gi"}},
}


#: the Dockerfile, from the build context (a zswarm checkout: it copies pyproject.toml and every package folder)
DOCKERFILE = "compose/Dockerfile"


def is_checkout(folder: Path) -> bool:
    """Whether ``folder`` can be the images' build context: a zswarm source tree, with the
    Dockerfile and the pyproject.toml it installs from."""
    return (folder / DOCKERFILE).is_file() and (folder / "pyproject.toml").is_file()


def source_tree() -> Path | None:
    """The zswarm checkout this package runs from (an editable install: ``compose/`` is this
    module's folder), or None (installed from a wheel: no Dockerfile, no pyproject.toml)."""
    root = Path(__file__).resolve().parent.parent
    return root if is_checkout(root) else None


def build_context(compose_dir: Path, context: str | None = None, candidates: tuple[Path | None, ...] | None = None) -> str:
    """The compose file's build context, relative to ``compose_dir`` (where the file goes):
    ``context`` as given (relative to the file: a file written for another place or host may
    name a checkout that is not here; :func:`context_warning` says so), else the first
    checkout (:func:`is_checkout`) of ``candidates`` (default: the current directory, then
    :func:`source_tree`, the checkout zswarm runs from). ScenarioError, one line, when none
    is one (zswarm installed from a wheel, run outside a checkout)."""
    if context is not None:
        return context
    if candidates is None:
        candidates = (Path.cwd(), source_tree())
    for folder in candidates:
        if folder is not None and is_checkout(folder):
            return os.path.relpath(folder.resolve(), compose_dir.resolve())
    raise ScenarioError(
        f"no zswarm checkout to build the images from ({DOCKERFILE} is in neither the current directory nor the installed "
        "zswarm): run it in a checkout or give --context <checkout> (relative to the compose file)"
    )


def context_warning(compose_dir: Path, context: str) -> str | None:
    """One line when the build context ``context`` (relative to ``compose_dir``) holds no
    Dockerfile here (`docker compose up --build` there would fail), else None. A URL is the
    builder's to fetch."""
    where = Path(os.path.normpath(compose_dir / context))  # lexically: the compose file's folder may not exist yet
    if "://" in context or context.startswith("git@") or is_checkout(where):
        return None
    return (
        f"warning: --context {context}: {where} has no {DOCKERFILE} and pyproject.toml here "
        "(the build context is a zswarm checkout, relative to the compose file)"
    )


#: the images' default prefix and tag: zswarm-agent:latest etc., the names the Dockerfile's header builds
IMAGE_PREFIX, IMAGE_TAG = "zswarm", "latest"


def image(prefix: str, target: str, tag: str) -> str:
    """The image of a Dockerfile target: ``<prefix>-<target>:<tag>`` (``registry.example.org/lab/zswarm``
    gives ``registry.example.org/lab/zswarm-agent:v1``)."""
    return f"{prefix}-{target}:{tag}"


def pull_policy(prefix: str, tag: str) -> str:
    """``imagePullPolicy`` for images ``<prefix>-*:<tag>``. The rule: a pinned tag (anything
    but ``latest``) is ``IfNotPresent`` (the tag names one build; a node that has it has the
    right one); ``latest`` from a registry (a prefix with a ``/``: ``ghcr.io/lab/zswarm``) is
    ``Always`` (the tag moves: a node's copy may be stale); ``latest`` with a bare prefix
    (``zswarm``, the default) is ``IfNotPresent``: images built or side-loaded on the nodes
    (``kind load``, ``k3s ctr images import``), which no registry serves."""
    if tag != "latest":
        return "IfNotPresent"
    return "Always" if "/" in prefix else "IfNotPresent"


def check_image_names(prefix: str, tag: str) -> None:
    """ScenarioError (one line) unless ``prefix`` and ``tag`` make image references."""
    import re

    if not re.fullmatch(r"[a-z0-9]([a-z0-9._/:-]*[a-z0-9])?", prefix) or prefix.endswith(":"):
        raise ScenarioError(
            f"--image-prefix {prefix!r}: expected an image name prefix such as zswarm or registry.example.org/lab/zswarm"
        )
    if not re.fullmatch(r"[A-Za-z0-9_][A-Za-z0-9_.-]{0,127}", tag):
        raise ScenarioError(f"--tag {tag!r}: expected an image tag (letters, digits, _ . -, at most 128)")


def _heartbeat_check(interval: str = "5s", start: str = "30s") -> dict:
    return {
        "test": ["CMD-SHELL", probe_command(HEARTBEAT_IN_CONTAINER)],
        "interval": interval,
        "timeout": "3s",
        "retries": 3,
        "start_period": start,
    }


def compose(
    sc: Scenario, context: str = "..", image_prefix: str = "zswarm", volume: str | None = None, tag: str = "latest"
) -> dict[str, Any]:
    """The compose document for ``sc`` (resolved, with a run id). ``context``: the build
    context (the repository root) relative to where the file will live; ``volume``: a named
    volume for the run folder instead of ``./runs`` beside the file; the images are
    ``<image_prefix>-agent:<tag>`` etc. (:func:`image`)."""
    run = sc.run_id
    endpoint = f"tcp/router:{ROUTER_PORT}"
    env = {"ZSWARM_RUN": run, "ZSWARM_CONNECT": endpoint}
    runs = f"{volume or './runs'}:{RUNS_IN_CONTAINER}"

    def build(target: str) -> dict:
        return {"context": context, "dockerfile": DOCKERFILE, "target": target}

    def deploy(condition: str, memory: str | None = None) -> dict:
        d: dict[str, Any] = {"restart_policy": {"condition": condition, "delay": "2s", "max_attempts": RESTARTS}}
        if memory:
            d["resources"] = {"limits": {"memory": memory}}
        return d

    router_up = {"router": {"condition": "service_healthy"}}
    services: dict[str, Any] = {
        "router": {
            "image": image(image_prefix, "agent", tag),
            "build": build("agent"),
            "init": True,
            "entrypoint": ["zswarm", "router", "--listen", f"tcp/0.0.0.0:{ROUTER_PORT}", "--exit-after-run", run],
            "healthcheck": _heartbeat_check(start="10s"),
            "restart": "on-failure",
            "deploy": deploy("on-failure"),
        },
        "world": {
            "image": image(image_prefix, "world", tag),
            "build": build("world"),
            "init": True,
            "command": ["--scenario", SCENARIO_IN_CONTAINER, "--out", f"{RUNS_IN_CONTAINER}/{run}"],
            "environment": dict(env),
            "volumes": [f"./scenario.json:{SCENARIO_IN_CONTAINER}:ro", runs],
            "depends_on": dict(router_up),
            "restart": f"on-failure:{RESTARTS}",
            "deploy": deploy("on-failure"),
        },
    }
    for i in range(sc.agents):
        services[f"agent-{i}"] = {
            "image": image(image_prefix, "agent", tag),
            "build": build("agent"),
            "init": True,
            "hostname": f"agent-{i}",
            "environment": {**env, "ZSWARM_AGENT_ID": str(i)},
            "depends_on": dict(router_up),
            "restart": f"on-failure:{RESTARTS}",
            "deploy": deploy("on-failure", "160M"),
        }
    services["report"] = {
        "image": image(image_prefix, "report", tag),
        "build": build("report"),
        "init": True,
        # it starts with the others and waits for the world's summary itself: no depends_on
        # (podman-compose does not wait for service_completed_successfully, and podman 4.3
        # cannot start a container whose dependency has exited)
        "entrypoint": ["zswarm", "report", f"{RUNS_IN_CONTAINER}/{run}", "--wait", str(REPORT_WAIT_S)],
        # the run and the router: it watches the world's liveliness token, so a lost world ends its wait
        "environment": dict(env),
        "volumes": [runs],
        "restart": "no",
        "deploy": deploy("none"),
    }
    doc: dict[str, Any] = {"name": f"zswarm-{run}".lower(), "services": services}
    if volume:
        doc["volumes"] = {volume: {}}
    return doc


def _scalar(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return json.dumps(v)
    return json.dumps(str(v), ensure_ascii=False)  # a JSON string is a YAML double-quoted scalar


def to_yaml(doc: Any, indent: int = 0) -> str:
    """Block-style YAML for nested dicts and lists of scalars, dicts and lists."""
    pad = "  " * indent
    lines: list[str] = []
    if isinstance(doc, dict):
        if not doc:
            return pad + "{}\n"
        for k, v in doc.items():
            if isinstance(v, (dict, list)) and v:
                lines.append(f"{pad}{_scalar(k) if not str(k).replace('-', '').replace('_', '').isalnum() else k}:\n")
                lines.append(to_yaml(v, indent + 1))
            else:
                key = k if str(k).replace("-", "").replace("_", "").isalnum() else _scalar(k)
                lines.append(f"{pad}{key}: {'{}' if v == {} else '[]' if v == [] else _scalar(v)}\n")
    elif isinstance(doc, list):
        for v in doc:
            if isinstance(v, dict) and v:
                first, *rest = to_yaml(v, indent + 1).splitlines(keepends=True)
                lines.append(f"{pad}- {first.lstrip()}")
                lines.extend(rest)
            elif isinstance(v, list) and v:
                lines.append(f"{pad}-\n{to_yaml(v, indent + 1)}")
            else:
                lines.append(f"{pad}- {_scalar(v)}\n")
    else:
        lines.append(pad + _scalar(doc) + "\n")
    return "".join(lines)


def kube(
    sc: Scenario, image_prefix: str = IMAGE_PREFIX, host_path: str | None = None, tag: str = IMAGE_TAG
) -> dict[str, list[dict[str, Any]]]:
    """Kubernetes manifests for ``sc`` (resolved, with a run id), by file name. Everything
    is a Job, so the run finishes: the router (with a Service; it leaves once the run is
    over), the world, the agents as one Indexed Job (``completions = parallelism = N``; the
    pod with completion index i is agent i; ``restartPolicy: OnFailure``, so an agent that
    exited 0 is never started again), and a report Job that waits for the world's summary.
    The run folder is a PersistentVolumeClaim, or ``host_path`` on a single-node cluster."""
    run = sc.run_id
    pull = pull_policy(image_prefix, tag)
    labels = {"app.kubernetes.io/part-of": "zswarm", "zswarm/run": run}
    endpoint = f"tcp/zswarm-router:{ROUTER_PORT}"
    env = [
        {"name": "ZSWARM_RUN", "value": run},
        {"name": "ZSWARM_CONNECT", "value": endpoint},
        {"name": "ZSWARM_HEARTBEAT", "value": HEARTBEAT_IN_CONTAINER},
    ]
    security = {"runAsNonRoot": True, "runAsUser": 10001, "fsGroup": 10001}

    def meta(name: str, component: str) -> dict:
        return {"name": name, "labels": {**labels, "app.kubernetes.io/component": component}}

    def heartbeat_probe(delay: int) -> dict:
        # a shell test of the file's age: no Python, no Zenoh session per probe
        return {
            "exec": {"command": ["sh", "-c", probe_command(HEARTBEAT_IN_CONTAINER)]},
            "initialDelaySeconds": delay,
            "periodSeconds": 10,
            "timeoutSeconds": 2,
            "failureThreshold": 3,
        }

    def job(name: str, component: str, container: dict, volumes: list | None = None, **spec) -> dict:
        pod: dict[str, Any] = {"restartPolicy": "OnFailure", "securityContext": security, "containers": [container]}
        if volumes:
            pod["volumes"] = volumes
        return {
            "apiVersion": "batch/v1",
            "kind": "Job",
            "metadata": meta(name, component),
            "spec": {
                **spec,
                "template": {"metadata": {"labels": {**labels, "app.kubernetes.io/component": component}}, "spec": pod},
            },
        }

    runs_volume = (
        {"name": "runs", "hostPath": {"path": host_path, "type": "DirectoryOrCreate"}}
        if host_path
        else {"name": "runs", "persistentVolumeClaim": {"claimName": "zswarm-runs"}}
    )
    runs_mount = {"name": "runs", "mountPath": RUNS_IN_CONTAINER}
    config = {
        "apiVersion": "v1",
        "kind": "ConfigMap",
        "metadata": meta("zswarm-scenario", "scenario"),
        "data": {"scenario.json": to_json_text(sc)},
    }
    storage = []
    if not host_path:
        storage.append(
            {
                "apiVersion": "v1",
                "kind": "PersistentVolumeClaim",
                "metadata": meta("zswarm-runs", "runs"),
                # the world writes, then the report reads: one pod at a time
                "spec": {"accessModes": ["ReadWriteOnce"], "resources": {"requests": {"storage": "1Gi"}}},
            }
        )
    router_sel = {"app.kubernetes.io/component": "router", "zswarm/run": run}
    router = [
        job(
            "zswarm-router",
            "router",
            {
                "name": "router",
                "image": image(image_prefix, "agent", tag),
                "imagePullPolicy": pull,
                "command": ["zswarm", "router", "--listen", f"tcp/0.0.0.0:{ROUTER_PORT}", "--exit-after-run", run],
                "env": env,
                "ports": [{"containerPort": ROUTER_PORT, "name": "zenoh"}],
                "readinessProbe": {"tcpSocket": {"port": ROUTER_PORT}, "periodSeconds": 5},
                "resources": RESOURCES["router"],
            },
            backoffLimit=3,
        ),
        {
            "apiVersion": "v1",
            "kind": "Service",
            "metadata": meta("zswarm-router", "router"),
            "spec": {"selector": router_sel, "ports": [{"name": "zenoh", "port": ROUTER_PORT, "targetPort": ROUTER_PORT}]},
        },
    ]
    world = job(
        "zswarm-world",
        "world",
        {
            "name": "world",
            "image": image(image_prefix, "world", tag),
            "imagePullPolicy": pull,
            "args": ["--scenario", SCENARIO_IN_CONTAINER, "--out", f"{RUNS_IN_CONTAINER}/{run}"],
            "env": env,
            "readinessProbe": heartbeat_probe(10),
            "livenessProbe": heartbeat_probe(120),
            "volumeMounts": [{"name": "scenario", "mountPath": "/etc/zswarm", "readOnly": True}, runs_mount],
            "resources": RESOURCES["world"],
        },
        volumes=[{"name": "scenario", "configMap": {"name": "zswarm-scenario"}}, runs_volume],
        backoffLimit=2,
    )
    agents = job(
        "zswarm-agent",
        "agent",
        {
            "name": "agent",
            "image": image(image_prefix, "agent", tag),
            "imagePullPolicy": pull,
            "env": env,  # the id: JOB_COMPLETION_INDEX, which Kubernetes sets in each pod
            "livenessProbe": heartbeat_probe(60),
            "resources": RESOURCES["agent"],
        },
        completionMode="Indexed",
        completions=sc.agents,
        parallelism=sc.agents,
        backoffLimit=sc.agents,  # restarts of failed agents, over all indices
    )
    report = job(
        "zswarm-report",
        "report",
        {
            "name": "report",
            "image": image(image_prefix, "report", tag),
            "imagePullPolicy": pull,
            "command": ["zswarm", "report", f"{RUNS_IN_CONTAINER}/{run}", "--wait", str(REPORT_WAIT_S)],
            "env": env[:2],  # the run and the router: a lost world ends the wait (no heartbeat: no probe)
            "volumeMounts": [runs_mount],
            "resources": RESOURCES["report"],
        },
        volumes=[runs_volume],
        backoffLimit=1,
    )
    return {
        "00-scenario.yaml": [config, *storage],
        "10-router.yaml": router,
        "20-world.yaml": [world],
        "30-agents.yaml": [agents],
        "40-report.yaml": [report],
    }


def to_json_text(sc: Scenario) -> str:
    from zswarm.config import to_json

    return to_json(sc).decode()
