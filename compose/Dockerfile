# zswarm images, one multi-stage file (build from the repository root):
#   docker build -f compose/Dockerfile --target agent  -t zswarm-agent .
#   docker build -f compose/Dockerfile --target world  -t zswarm-world .
# agent: the flocking brain, the router and the health check, no PyBullet, no rerun (an
# agent needs neither); world: physics, sensors, the radio medium, and the recorder of
# the run (it writes recording.rrd, metrics.csv and the reports: it holds the truth).
FROM python:3.11-slim AS base
ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    OPENBLAS_NUM_THREADS=1
WORKDIR /src
COPY pyproject.toml README.md ./
# every folder pyproject.toml's package-dir maps into zswarm (tests/test_deploy.py checks)
COPY base base
COPY wire wire
COPY config config
COPY sensors sensors
COPY world world
COPY agent agent
COPY results results
COPY launch launch
COPY compose compose
COPY cli cli
RUN useradd --create-home --uid 10001 zswarm && mkdir /runs && chown zswarm /runs

FROM base AS agent
# the project's own dependencies, read from pyproject.toml, without PyBullet
RUN python -c "import subprocess, sys, tomllib; deps = [d for d in tomllib.load(open('pyproject.toml', 'rb'))['project']['dependencies'] if not d.lower().startswith('pybullet')]; subprocess.check_call([sys.executable, '-m', 'pip', 'install', *deps])" \
    && pip install --no-deps . \
    && rm -rf /src
WORKDIR /home/zswarm
USER 10001
# healthy once this agent's liveliness token is visible (ZSWARM_RUN, ZSWARM_CONNECT, ZSWARM_AGENT_ID)
HEALTHCHECK --interval=10s --timeout=8s --start-period=60s --retries=3 CMD ["zswarm", "health", "--timeout", "5"]
ENTRYPOINT ["python", "-m", "zswarm.agent"]

FROM base AS world
# the project itself, from this source: its dependency ranges are pinned in pyproject.toml
# hadolint ignore=DL3013
RUN pip install ".[viz]" && rm -rf /src
WORKDIR /home/zswarm
USER 10001
HEALTHCHECK --interval=10s --timeout=8s --start-period=120s --retries=3 CMD ["zswarm", "health", "--role", "world", "--timeout", "5"]
ENTRYPOINT ["zswarm", "world"]
