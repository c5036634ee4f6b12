"""Deployment files for a swarm of standing-alone processes (docker compose, Swarm mode).

:func:`compose` builds the compose document for a resolved scenario: a Zenoh router, the
world (which records the run into a named volume), one service per agent, and a report
job once the world has finished; health checks on liveliness tokens (``zswarm health``),
restart policies, ``depends_on`` with health conditions, and ``deploy`` keys so that the
same file serves ``docker stack deploy``. :func:`to_yaml` writes it without a YAML library
(the subset compose needs: mappings, lists, strings, numbers, booleans).
"""

from __future__ import annotations

import json
from typing import Any

from zswarm.config import Scenario

ROUTER_PORT = 7447
SCENARIO_IN_CONTAINER = "/etc/zswarm/scenario.json"


def compose(sc: Scenario, context: str = "..", image_prefix: str = "zswarm") -> dict[str, Any]:
    """The compose document for ``sc`` (resolved, with a run id). ``context``: the build
    context (the repository root) relative to where the file will live."""
    run = sc.run_id
    endpoint = f"tcp/router:{ROUTER_PORT}"
    env = {"ZSWARM_RUN": run, "ZSWARM_CONNECT": endpoint}

    def build(target: str) -> dict:
        return {"context": context, "dockerfile": "compose/Dockerfile", "target": target}

    def deploy(condition: str, memory: str | None = None) -> dict:
        d: dict[str, Any] = {"restart_policy": {"condition": condition, "delay": "2s", "max_attempts": 5}}
        if memory:
            d["resources"] = {"limits": {"memory": memory}}
        return d

    router_up = {"router": {"condition": "service_healthy"}}
    services: dict[str, Any] = {
        "router": {
            "image": f"{image_prefix}-agent:latest",
            "build": build("agent"),
            "entrypoint": ["zswarm", "router", "--listen", f"tcp/0.0.0.0:{ROUTER_PORT}"],
            "healthcheck": {
                "test": ["CMD", "python", "-c", f"import socket; socket.create_connection(('127.0.0.1', {ROUTER_PORT}), 2)"],
                "interval": "5s",
                "timeout": "3s",
                "retries": 10,
            },
            "restart": "unless-stopped",
            "deploy": deploy("any"),
        },
        "world": {
            "image": f"{image_prefix}-world:latest",
            "build": build("world"),
            "command": ["--scenario", SCENARIO_IN_CONTAINER, "--out", f"/runs/{run}"],
            "environment": dict(env),
            "configs": [{"source": "scenario", "target": SCENARIO_IN_CONTAINER}],
            "volumes": ["runs:/runs"],
            "depends_on": dict(router_up),
            "restart": "on-failure",
            "deploy": deploy("on-failure"),
        },
    }
    for i in range(sc.agents):
        services[f"agent-{i}"] = {
            "image": f"{image_prefix}-agent:latest",
            "build": build("agent"),
            "hostname": f"agent-{i}",
            "environment": {**env, "ZSWARM_AGENT_ID": str(i)},
            "depends_on": dict(router_up),
            "restart": "on-failure",
            "deploy": deploy("on-failure", "128M"),
        }
    services["report"] = {
        "image": f"{image_prefix}-world:latest",
        "entrypoint": ["zswarm", "report", f"/runs/{run}"],
        "volumes": ["runs:/runs"],
        "depends_on": {"world": {"condition": "service_completed_successfully"}},
        "restart": "no",
        "deploy": deploy("none"),
    }
    return {
        "name": f"zswarm-{run}".lower(),
        "services": services,
        "volumes": {"runs": {}},
        "configs": {"scenario": {"file": "./scenario.json"}},
    }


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


def kube(sc: Scenario, image_prefix: str = "zswarm") -> dict[str, list[dict[str, Any]]]:
    """Kubernetes manifests for ``sc`` (resolved, with a run id), by file name: the
    scenario as a ConfigMap, the router (Deployment + Service), the world (a Job), the
    agents (one StatefulSet of ``sc.agents`` replicas: pod ``agent-<i>`` is agent i, from
    its host name's ordinal, and a headless Service for their names)."""
    run = sc.run_id
    labels = {"app.kubernetes.io/part-of": "zswarm", "zswarm/run": run}
    endpoint = f"tcp/zswarm-router:{ROUTER_PORT}"
    env = [{"name": "ZSWARM_RUN", "value": run}, {"name": "ZSWARM_CONNECT", "value": endpoint}]

    def meta(name: str, component: str) -> dict:
        return {"name": name, "labels": {**labels, "app.kubernetes.io/component": component}}

    def probe(*health: str, delay: int = 10) -> dict:
        return {
            "exec": {"command": ["zswarm", "health", *health, "--timeout", "5"]},
            "initialDelaySeconds": delay,
            "periodSeconds": 10,
            "timeoutSeconds": 8,
        }

    config = {
        "apiVersion": "v1",
        "kind": "ConfigMap",
        "metadata": meta("zswarm-scenario", "scenario"),
        "data": {"scenario.json": to_json_text(sc)},
    }
    router_sel = {"app.kubernetes.io/component": "router", "zswarm/run": run}
    router = [
        {
            "apiVersion": "apps/v1",
            "kind": "Deployment",
            "metadata": meta("zswarm-router", "router"),
            "spec": {
                "replicas": 1,
                "selector": {"matchLabels": router_sel},
                "template": {
                    "metadata": {"labels": {**labels, "app.kubernetes.io/component": "router"}},
                    "spec": {
                        "securityContext": {"runAsNonRoot": True, "runAsUser": 10001},
                        "containers": [
                            {
                                "name": "router",
                                "image": f"{image_prefix}-agent:latest",
                                "imagePullPolicy": "IfNotPresent",
                                "command": ["zswarm", "router", "--listen", f"tcp/0.0.0.0:{ROUTER_PORT}"],
                                "ports": [{"containerPort": ROUTER_PORT, "name": "zenoh"}],
                                "readinessProbe": {"tcpSocket": {"port": ROUTER_PORT}, "periodSeconds": 5},
                                "resources": {"requests": {"cpu": "100m", "memory": "64Mi"}, "limits": {"memory": "256Mi"}},
                            }
                        ],
                    },
                },
            },
        },
        {
            "apiVersion": "v1",
            "kind": "Service",
            "metadata": meta("zswarm-router", "router"),
            "spec": {"selector": router_sel, "ports": [{"name": "zenoh", "port": ROUTER_PORT, "targetPort": ROUTER_PORT}]},
        },
    ]
    world = {
        "apiVersion": "batch/v1",
        "kind": "Job",
        "metadata": meta("zswarm-world", "world"),
        "spec": {
            "backoffLimit": 2,
            "template": {
                "metadata": {"labels": {**labels, "app.kubernetes.io/component": "world"}},
                "spec": {
                    "restartPolicy": "OnFailure",
                    "securityContext": {"runAsNonRoot": True, "runAsUser": 10001},
                    "containers": [
                        {
                            "name": "world",
                            "image": f"{image_prefix}-world:latest",
                            "imagePullPolicy": "IfNotPresent",
                            "args": ["--scenario", SCENARIO_IN_CONTAINER, "--out", f"/runs/{run}"],
                            "env": env,
                            "readinessProbe": probe("--role", "world"),
                            "volumeMounts": [
                                {"name": "scenario", "mountPath": "/etc/zswarm", "readOnly": True},
                                {"name": "runs", "mountPath": "/runs"},
                            ],
                            "resources": {"requests": {"cpu": "1", "memory": "1Gi"}, "limits": {"memory": "2Gi"}},
                        }
                    ],
                    # the run folder: replace with a PersistentVolumeClaim to keep it after the Job
                    "volumes": [{"name": "scenario", "configMap": {"name": "zswarm-scenario"}}, {"name": "runs", "emptyDir": {}}],
                },
            },
        },
    }
    agent_sel = {"app.kubernetes.io/component": "agent", "zswarm/run": run}
    agents = [
        {
            "apiVersion": "v1",
            "kind": "Service",
            "metadata": meta("agent", "agent"),
            "spec": {"clusterIP": "None", "selector": agent_sel},
        },
        {
            "apiVersion": "apps/v1",
            "kind": "StatefulSet",
            "metadata": meta("agent", "agent"),
            "spec": {
                "serviceName": "agent",
                "replicas": sc.agents,
                "podManagementPolicy": "Parallel",
                "selector": {"matchLabels": agent_sel},
                "template": {
                    "metadata": {"labels": {**labels, "app.kubernetes.io/component": "agent"}},
                    "spec": {
                        "securityContext": {"runAsNonRoot": True, "runAsUser": 10001},
                        "containers": [
                            {
                                "name": "agent",
                                "image": f"{image_prefix}-agent:latest",
                                "imagePullPolicy": "IfNotPresent",
                                "env": env,  # the id: pod agent-<i> is agent i
                                "readinessProbe": probe(),
                                "livenessProbe": probe(delay=60),
                                "resources": {"requests": {"cpu": "50m", "memory": "48Mi"}, "limits": {"memory": "128Mi"}},
                            }
                        ],
                    },
                },
            },
        },
    ]
    return {"00-scenario.yaml": [config], "10-router.yaml": router, "20-world.yaml": [world], "30-agents.yaml": agents}


def to_json_text(sc: Scenario) -> str:
    from zswarm.config import to_json

    return to_json(sc).decode()
