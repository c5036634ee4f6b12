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

#: the largest RSS measured of each process [MB], the base of its memory limit:
#: agent 61.6 and world 400 (bench/RESULTS.md, scale table, N = 300, no recording); the world
#: recording, 409 (`zswarm run --seed 1 --duration 15 --out D`: world_max_rss_mb); the router,
#: 53 (its VmHWM in /proc during `zswarm run --seed 1 --duration 10 --no-record`, N = 9); the
#: report, 110 (`/usr/bin/time -v zswarm report D` of that recorded run; it grows with the run)
MEASURED_PEAK_MB = {"agent": 61.6, "world": 409, "router": 53, "report": 110}
#: the rule for every memory limit, in compose and in Kubernetes: at least this × the peak
MEMORY_LIMIT_FACTOR = 2

#: resource requests from the scale bench (bench/RESULTS.md, realtime, N = 100, 2-core VM):
#: an agent used ≈ 0.33 CPU-s over ≈ 40 s (≈ 10 mCPU), RSS 46 MB (PSS 20 MB); the world
#: ≈ 10 CPU-s over ≈ 40 s (≈ 0.25 CPU), RSS 380 MB. Requests hold that with margin; limits
#: are MEMORY_LIMIT_FACTOR × MEASURED_PEAK_MB or more, rounded up (tests/test_deploy.py checks).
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


class Anchored(dict):
    """A mapping :func:`to_yaml` writes with a YAML anchor (``key: &name``), for :class:`Alias`
    to name: compose's ``x-`` extension fields are where such shared parts live."""

    def __init__(self, name: str, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.anchor = name


class Alias:
    """A reference :func:`to_yaml` writes as ``*name`` to an :class:`Anchored` mapping; as the
    value of key ``<<`` it is a YAML merge key (the mapping's keys, then the ones beside it)."""

    def __init__(self, target: Anchored):
        self.anchor, self.target = target.anchor, target


#: a service's memory limit in compose units, from RESOURCES' Kubernetes quantities (160Mi -> 160M)
def _compose_memory(service: str) -> str:
    quantity = RESOURCES[service]["limits"]["memory"]
    return quantity[:-2] + {"Mi": "M", "Gi": "G"}[quantity[-2:]]


def compose(
    sc: Scenario, context: str = "..", image_prefix: str = "zswarm", volume: str | None = None, tag: str = "latest"
) -> dict[str, Any]:
    """The compose document for ``sc`` (resolved, with a run id). ``context``: the build
    context (the repository root) relative to where the file will live; ``volume``: a named
    volume for the run folder instead of ``./runs`` beside the file; the images are
    ``<image_prefix>-agent:<tag>`` etc. (:func:`image`). The agents are one ``x-agent``
    anchor merged into each ``agent-<i>`` (``<<: *agent``) with only its host name and id
    beside it; every service has the memory limit of RESOURCES (the same as in Kubernetes)."""
    run = sc.run_id
    env = Anchored("run-env", {"ZSWARM_RUN": run, "ZSWARM_CONNECT": f"tcp/router:{ROUTER_PORT}"})
    runs = f"{volume or './runs'}:{RUNS_IN_CONTAINER}"

    def service(target: str, limits: str, restart: str, **keys) -> dict:
        return {
            "image": image(image_prefix, target, tag),
            "build": {"context": context, "dockerfile": DOCKERFILE, "target": target},
            "init": True,  # an init as PID 1: SIGTERM stops the process, a crash is an exit code
            **keys,
            "restart": restart,
            "deploy": {
                "restart_policy": {
                    "condition": "none" if restart == "no" else "on-failure",
                    "delay": "2s",
                    "max_attempts": RESTARTS,
                },
                "resources": {"limits": {"memory": _compose_memory(limits)}},
            },
        }

    router_up = {"router": {"condition": "service_healthy"}}
    agent = Anchored("agent", service("agent", "agent", f"on-failure:{RESTARTS}", depends_on=router_up))
    services: dict[str, Any] = {
        "router": service(
            "agent",
            "router",
            "on-failure",
            entrypoint=["zswarm", "router", "--listen", f"tcp/0.0.0.0:{ROUTER_PORT}", "--exit-after-run", run],
            healthcheck=_heartbeat_check(start="10s"),
        ),
        "world": service(
            "world",
            "world",
            f"on-failure:{RESTARTS}",
            command=["--scenario", SCENARIO_IN_CONTAINER, "--out", f"{RUNS_IN_CONTAINER}/{run}"],
            environment=Alias(env),
            volumes=[f"./scenario.json:{SCENARIO_IN_CONTAINER}:ro", runs],
            depends_on=router_up,
        ),
    }
    for i in range(sc.agents):
        services[f"agent-{i}"] = {
            "<<": Alias(agent),
            "hostname": f"agent-{i}",
            "environment": {"<<": Alias(env), "ZSWARM_AGENT_ID": str(i)},
        }
    services["report"] = service(
        "report",
        "report",
        "no",
        # it starts with the others and waits for the world's summary itself (--wait), watching
        # the world's token (ZSWARM_RUN, ZSWARM_CONNECT): a lost world ends its wait. Not
        # depends_on world service_completed_successfully: podman-compose 1.6.0 makes that
        # `podman wait --condition=stopped` plus `--requires=world`, and podman 4.3.1 then
        # starts the completed world again when it starts the report (docs/deploy.md)
        entrypoint=["zswarm", "report", f"{RUNS_IN_CONTAINER}/{run}", "--wait", str(REPORT_WAIT_S)],
        environment=Alias(env),
        volumes=[runs],
    )
    doc: dict[str, Any] = {"name": f"zswarm-{run}".lower(), "x-run-env": env, "x-agent": agent, "services": services}
    if volume:
        doc["volumes"] = {volume: {}}
    return doc


def _scalar(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return json.dumps(v)
    return json.dumps(str(v), ensure_ascii=False)  # a JSON string is a YAML double-quoted scalar


def _key(k: Any) -> str:
    """A mapping key: bare if it is a plain word (or ``<<``, the merge key), else quoted."""
    return str(k) if k == "<<" or str(k).replace("-", "").replace("_", "").isalnum() else _scalar(k)


def to_yaml(doc: Any, indent: int = 0) -> str:
    """Block-style YAML for nested dicts and lists of scalars, dicts and lists; an
    :class:`Anchored` mapping gets its anchor, an :class:`Alias` is written ``*name``."""
    pad = "  " * indent
    lines: list[str] = []
    if isinstance(doc, dict):
        if not doc:
            return pad + "{}\n"
        for k, v in doc.items():
            if isinstance(v, Alias):
                lines.append(f"{pad}{_key(k)}: *{v.anchor}\n")
            elif isinstance(v, (dict, list)) and v:
                lines.append(f"{pad}{_key(k)}:{f' &{v.anchor}' if isinstance(v, Anchored) else ''}\n")
                lines.append(to_yaml(v, indent + 1))
            else:
                lines.append(f"{pad}{_key(k)}: {'{}' if v == {} else '[]' if v == [] else _scalar(v)}\n")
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


#: the uid and gid every image's processes run as (the Dockerfile's useradd)
UID = 10001
#: how long a finished Job (and its pods' logs) stays before Kubernetes deletes it [s]: a day
#: to read the logs, then a second run in the namespace meets none of this run's Jobs
TTL_AFTER_FINISHED_S = 86400
#: activeDeadlineSeconds of every Job: the scenario's longest flight (take-off timeout + hover +
#: duration) × DEADLINE_FLIGHT_FACTOR + DEADLINE_STARTUP_S. The factor: lockstep N = 300 flew
#: at 0.43 × real time on the 2-core scale-bench VM (bench/RESULTS.md), 1 / 0.43 ≈ 2.3; the
#: start-up allowance covers image pulls, a Pending claim, the agents' waits for the world
#: and the report's figures.
DEADLINE_FLIGHT_FACTOR = 3
DEADLINE_STARTUP_S = 900
#: how long an agent waits for the world's scenario before it exits 3 (zswarm agent
#: --scenario-timeout's default) and how long one session waits for a router [s];
#: tests/test_deploy.py checks them against zswarm.agent
AGENT_SCENARIO_WAIT_S = 120
AGENT_CONNECT_S = 10
#: the agents' startupProbe: period × failures. The agent's heartbeat says "waiting for world"
#: (healthy) from its start for its own wait for the scenario plus a connect, so the probe
#: passes within seconds; its window is longer than that wait all the same, so even an agent
#: whose first beat is late exits 3 by itself (ignored by the Job's podFailurePolicy) instead
#: of being killed by the kubelet (which would count)
STARTUP_PERIOD_S = 10
STARTUP_FAILURES = (AGENT_SCENARIO_WAIT_S + AGENT_CONNECT_S) // STARTUP_PERIOD_S + 6
#: retries of one agent index that failed by accident (exit 1, a crash, the OOM killer)
AGENT_RETRIES = RESTARTS
#: a run id for Kubernetes: object names are DNS labels (lowercase, digits, -) and the longest,
#: an agent pod's hostname zswarm-<run>-agent-<index>, stays within 63 characters
KUBE_RUN_MAX = 40


def flight_deadline_s(sc: Scenario) -> int:
    """The Jobs' activeDeadlineSeconds for ``sc`` (see DEADLINE_FLIGHT_FACTOR)."""
    longest = sc.takeoff_timeout_s + sc.hover_s + sc.duration_s
    return int(DEADLINE_FLIGHT_FACTOR * longest + DEADLINE_STARTUP_S)


def check_kube_run(run: str) -> str:
    """``run`` if it can name Kubernetes objects (``zswarm-<run>-…``), else ScenarioError (one line)."""
    import re

    if len(run) > KUBE_RUN_MAX or not re.fullmatch(r"[a-z0-9]([a-z0-9-]*[a-z0-9])?", run):
        raise ScenarioError(
            f"run id {run!r}: Kubernetes object names need 1-{KUBE_RUN_MAX} of lowercase letters, digits and - "
            "(starting and ending with a letter or digit)"
        )
    return run


def _zswarm_version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("zswarm")
    except PackageNotFoundError:
        return "unknown"


def _label_value(text: str) -> str:
    """``text`` as a label value (letters, digits, - _ ., at most 63)."""
    import re

    return re.sub(r"[^A-Za-z0-9_.-]", ".", text)[:63].strip("-_.") or "unknown"


#: container security context that meets the restricted Pod Security profile
RESTRICTED_CONTAINER = {
    "allowPrivilegeEscalation": False,
    "capabilities": {"drop": ["ALL"]},
    "runAsNonRoot": True,
    "runAsUser": UID,
    "runAsGroup": UID,
}


#: the pods' security context: non-root as the images' user, the runtime's seccomp profile
POD_SECURITY = {
    "runAsNonRoot": True,
    "runAsUser": UID,
    "runAsGroup": UID,
    "fsGroup": UID,
    "seccompProfile": {"type": "RuntimeDefault"},
}


def _failure_policy(*rules: tuple[str, str, list[int]]) -> dict:
    """A Job's podFailurePolicy: ``(action, container, exit codes)`` rules, and an evicted or
    preempted pod (a node drained), no failure of the process, not counted."""
    return {
        "rules": [
            *({"action": a, "onExitCodes": {"containerName": c, "operator": "In", "values": v}} for a, c, v in rules),
            {"action": "Ignore", "onPodConditions": [{"type": "DisruptionTarget"}]},
        ]
    }


def _heartbeat_probe(delay: int, period: int = 10, failures: int = 3) -> dict:
    """A probe of the heartbeat file: a shell test of its age, no Python, no Zenoh session per probe."""
    return {
        "exec": {"command": ["sh", "-c", probe_command(HEARTBEAT_IN_CONTAINER)]},
        "initialDelaySeconds": delay,
        "periodSeconds": period,
        "timeoutSeconds": 2,
        "failureThreshold": failures,
    }


class _Kube:
    """What every manifest of one run shares (names, labels, images, the run folder's volume),
    and the objects, one method each; :func:`kube` puts them in their files."""

    def __init__(self, sc: Scenario, image_prefix: str, host_path: str | None, tag: str, storage_class: str | None):
        self.sc, self.run = sc, check_kube_run(sc.run_id)
        self.image_prefix, self.tag, self.host_path, self.storage_class = image_prefix, tag, host_path, storage_class
        self.pull = pull_policy(image_prefix, tag)
        self.prefix = f"zswarm-{self.run}"
        self.instance = {"app.kubernetes.io/name": "zswarm", "app.kubernetes.io/instance": self.run}
        self.labels = {
            **self.instance,
            "app.kubernetes.io/version": _label_value(tag if tag != IMAGE_TAG else _zswarm_version()),
            "app.kubernetes.io/part-of": "zswarm",
            "app.kubernetes.io/managed-by": "zswarm-kube",
            "zswarm/run": self.run,
        }
        self.env = [
            {"name": "ZSWARM_RUN", "value": self.run},
            {"name": "ZSWARM_CONNECT", "value": f"tcp/{self.prefix}-router:{ROUTER_PORT}"},
            {"name": "ZSWARM_HEARTBEAT", "value": HEARTBEAT_IN_CONTAINER},
        ]
        self.account = self.prefix
        self.claim = f"{self.prefix}-runs"
        self.runs_volume = (
            {"name": "runs", "hostPath": {"path": host_path, "type": "DirectoryOrCreate"}}
            if host_path
            else {"name": "runs", "persistentVolumeClaim": {"claimName": self.claim}}
        )
        self.runs_mount = {"name": "runs", "mountPath": RUNS_IN_CONTAINER}

    def meta(self, name: str, component: str) -> dict:
        return {"name": name, "labels": {**self.labels, "app.kubernetes.io/component": component}}

    def container(self, name: str, target: str, **keys) -> dict:
        return {"name": name, "image": image(self.image_prefix, target, self.tag), "imagePullPolicy": self.pull, **keys}

    def chown(self) -> dict:
        """hostPath is root-owned (fsGroup does not apply to it): an init container hands the run
        folder to uid 10001, root with CHOWN alone: the one thing here the restricted profile
        forbids (--host-path only)."""
        return self.container(
            "chown-runs",
            "agent",
            command=["chown", f"{UID}:{UID}", RUNS_IN_CONTAINER],
            securityContext={
                "allowPrivilegeEscalation": False,
                "capabilities": {"drop": ["ALL"], "add": ["CHOWN"]},
                "runAsNonRoot": False,
                "runAsUser": 0,
            },
            volumeMounts=[{"name": "runs", "mountPath": RUNS_IN_CONTAINER}],
            resources={"requests": {"cpu": "10m", "memory": "16Mi"}, "limits": {"memory": "64Mi"}},
        )

    def job(self, name: str, component: str, container: dict, volumes: list | None = None, **spec) -> dict:
        pod: dict[str, Any] = {
            # Never: a failed pod is replaced, so podFailurePolicy decides what is retried
            "restartPolicy": "Never",
            "serviceAccountName": self.account,
            "automountServiceAccountToken": False,
            "securityContext": POD_SECURITY,
            "containers": [{**container, "securityContext": RESTRICTED_CONTAINER}],
        }
        if volumes:
            pod["volumes"] = volumes
            if self.host_path and any(v["name"] == "runs" for v in volumes):
                pod["initContainers"] = [self.chown()]
        return {
            "apiVersion": "batch/v1",
            "kind": "Job",
            "metadata": self.meta(f"{self.prefix}-{name}", component),
            "spec": {
                "ttlSecondsAfterFinished": TTL_AFTER_FINISHED_S,
                "activeDeadlineSeconds": flight_deadline_s(self.sc),
                **spec,
                "template": {
                    "metadata": {"labels": {**self.labels, "app.kubernetes.io/component": component}},
                    "spec": pod,
                },
            },
        }

    def scenario(self) -> list[dict]:
        """The scenario's ConfigMap, the token-less ServiceAccount, the run folder's claim."""
        config = {
            "apiVersion": "v1",
            "kind": "ConfigMap",
            "metadata": self.meta(f"{self.prefix}-scenario", "scenario"),
            "data": {"scenario.json": to_json_text(self.sc)},
        }
        account = {
            "apiVersion": "v1",
            "kind": "ServiceAccount",
            "metadata": self.meta(self.account, "serviceaccount"),
            "automountServiceAccountToken": False,  # no pod talks to the API server
        }
        if self.host_path:
            return [config, account]
        claim_spec: dict[str, Any] = {
            # the world writes while the report waits for its summary in the same folder, each
            # pod on any node: ReadWriteMany (NFS, CephFS, EFS, Azure Files …); docs/deploy.md
            "accessModes": ["ReadWriteMany"],
            "resources": {"requests": {"storage": "1Gi"}},
        }
        if self.storage_class:
            claim_spec["storageClassName"] = self.storage_class
        claim = {
            "apiVersion": "v1",
            "kind": "PersistentVolumeClaim",
            "metadata": self.meta(self.claim, "runs"),
            "spec": claim_spec,
        }
        return [config, account, claim]

    def router(self) -> list[dict]:
        """The router's Job, its Service, and the NetworkPolicy that admits only the run's pods."""
        selector = {**self.instance, "app.kubernetes.io/component": "router"}
        command = ["zswarm", "router", "--listen", f"tcp/0.0.0.0:{ROUTER_PORT}", "--exit-after-run", self.run]
        router = self.container(
            "router",
            "agent",
            command=command,
            env=self.env,
            ports=[{"containerPort": ROUTER_PORT, "name": "zenoh"}],
            readinessProbe={"tcpSocket": {"port": ROUTER_PORT}, "periodSeconds": 5},
            resources=RESOURCES["router"],
        )
        service = {
            "apiVersion": "v1",
            "kind": "Service",
            "metadata": self.meta(f"{self.prefix}-router", "router"),
            "spec": {"selector": selector, "ports": [{"name": "zenoh", "port": ROUTER_PORT, "targetPort": ROUTER_PORT}]},
        }
        policy = {
            # the bus: only this run's pods reach the router's port
            "apiVersion": "networking.k8s.io/v1",
            "kind": "NetworkPolicy",
            "metadata": self.meta(f"{self.prefix}-router", "router"),
            "spec": {
                "podSelector": {"matchLabels": selector},
                "policyTypes": ["Ingress"],
                "ingress": [
                    {
                        "from": [{"podSelector": {"matchLabels": self.instance}}],
                        "ports": [{"protocol": "TCP", "port": ROUTER_PORT}],
                    }
                ],
            },
        }
        job = self.job("router", "router", router, backoffLimit=3, podFailurePolicy=_failure_policy(("FailJob", "router", [2])))
        return [job, service, policy]

    def world(self) -> dict:
        world = self.container(
            "world",
            "world",
            args=["--scenario", SCENARIO_IN_CONTAINER, "--out", f"{RUNS_IN_CONTAINER}/{self.run}"],
            env=self.env,
            readinessProbe=_heartbeat_probe(10),
            livenessProbe=_heartbeat_probe(120),
            volumeMounts=[{"name": "scenario", "mountPath": "/etc/zswarm", "readOnly": True}, self.runs_mount],
            resources=RESOURCES["world"],
        )
        return self.job(
            "world",
            "world",
            world,
            volumes=[{"name": "scenario", "configMap": {"name": f"{self.prefix}-scenario"}}, self.runs_volume],
            backoffLimit=2,
            # 2 a bad scenario, 3 agents missing at start, 5 its run already flew into the folder:
            # a new pod would do the same
            podFailurePolicy=_failure_policy(("FailJob", "world", [2, 3, 5])),
        )

    def agents(self) -> dict:
        agent = self.container(
            "agent",
            "agent",
            env=self.env,  # the id: JOB_COMPLETION_INDEX, which Kubernetes sets in each pod
            # the heartbeat starts with the process ("waiting for world", healthy for the
            # agent's own wait + a connect, then it exits 3): the startupProbe passes within
            # seconds; it allows longer than that wait all the same (STARTUP_FAILURES)
            startupProbe=_heartbeat_probe(0, STARTUP_PERIOD_S, STARTUP_FAILURES),
            livenessProbe=_heartbeat_probe(0),
            resources=RESOURCES["agent"],
        )
        return self.job(
            "agent",
            "agent",
            agent,
            completionMode="Indexed",
            completions=self.sc.agents,
            parallelism=self.sc.agents,
            backoffLimitPerIndex=AGENT_RETRIES,  # an index that failed by accident: retried, others unaffected
            # 2 bad input (the same scenario for every index): no index can fly; 4 its world was gone
            # for 10 s: a new pod would wait for a world that does not come back; 3 no world served
            # the scenario within the wait (a slow world: an image pull, a Pending claim): not the
            # agent's failure, a new pod asks again, activeDeadlineSeconds bounds it
            podFailurePolicy=_failure_policy(("FailJob", "agent", [2]), ("FailIndex", "agent", [4]), ("Ignore", "agent", [3])),
        )

    def report(self) -> dict:
        report = self.container(
            "report",
            "report",
            command=["zswarm", "report", f"{RUNS_IN_CONTAINER}/{self.run}", "--wait", str(REPORT_WAIT_S)],
            env=self.env[:2],  # the run and the router: a lost world ends the wait (no heartbeat: no probe)
            volumeMounts=[self.runs_mount],
            resources=RESOURCES["report"],
        )
        return self.job(
            "report",
            "report",
            report,
            volumes=[self.runs_volume],
            backoffLimit=1,
            # 1 nothing within --wait, 2 a folder it cannot read, 4 the run ended without a summary
            podFailurePolicy=_failure_policy(("FailJob", "report", [1, 2, 4])),
        )

    def results(self) -> dict:
        """The pod to ``kubectl cp`` the run folder through (kubectl apply -f, after the report)."""
        copier = self.container(
            "results",
            "report",
            command=["sleep", "3600"],
            securityContext=RESTRICTED_CONTAINER,
            volumeMounts=[{**self.runs_mount, "readOnly": True}],
            resources={"requests": {"cpu": "10m", "memory": "16Mi"}, "limits": {"memory": "128Mi"}},
        )
        spec = {
            "restartPolicy": "Never",
            "serviceAccountName": self.account,
            "automountServiceAccountToken": False,
            "securityContext": POD_SECURITY,
            "activeDeadlineSeconds": 3600,  # gone within an hour, copied or not
            "containers": [copier],
            "volumes": [self.runs_volume],
        }
        return {"apiVersion": "v1", "kind": "Pod", "metadata": self.meta(f"{self.prefix}-results", "results"), "spec": spec}

    def kustomization(self, namespace: str, files: list[str]) -> dict:
        names = [image(self.image_prefix, t, self.tag).rsplit(":", 1)[0] for t in ("agent", "world", "report")]
        return {
            "apiVersion": "kustomize.config.k8s.io/v1beta1",
            "kind": "Kustomization",
            "namespace": namespace,
            "resources": files,
            # the operator's place to name other images (kustomize edit set image …): the manifests stay as written
            "images": [{"name": n, "newName": n, "newTag": self.tag} for n in names],
        }


def kube(
    sc: Scenario,
    image_prefix: str = IMAGE_PREFIX,
    host_path: str | None = None,
    tag: str = IMAGE_TAG,
    namespace: str = "zswarm",
    storage_class: str | None = None,
) -> dict[str, list[dict[str, Any]]]:
    """Kubernetes manifests for ``sc`` (resolved, with a run id: :func:`check_kube_run`), by
    file name. Everything is a Job, so the run finishes: the router (with a Service; it leaves
    once the run is over), the world, the agents as one Indexed Job (``completions =
    parallelism = N``; the pod with completion index i is agent i), and a report Job that
    waits for the world's summary. Every object is named ``zswarm-<run>-…`` and labelled
    with the recommended ``app.kubernetes.io/*`` labels (``instance`` = the run), so runs
    share a namespace; every pod meets the restricted Pod Security profile (not with
    ``host_path``: a hostPath volume and a root init container that hands it to uid 10001),
    runs as a ServiceAccount without a token, and only the run's pods reach the router (a
    NetworkPolicy). The run folder is a ReadWriteMany claim, or ``host_path`` on a
    single-node cluster. ``kustomization.yaml`` lists the files with their images and
    namespace; ``results-pod.yaml`` (not in it) is the pod to copy the results off the claim."""
    k = _Kube(sc, image_prefix, host_path, tag, storage_class)
    files: dict[str, list[dict[str, Any]]] = {
        "00-scenario.yaml": k.scenario(),
        "10-router.yaml": k.router(),
        "20-world.yaml": [k.world()],
        "30-agents.yaml": [k.agents()],
        "40-report.yaml": [k.report()],
    }
    return {**files, "kustomization.yaml": [k.kustomization(namespace, list(files))], "results-pod.yaml": [k.results()]}


def to_json_text(sc: Scenario) -> str:
    from zswarm.config import to_json

    return to_json(sc).decode()
