# zswarm images, one multi-stage file (build from the repository root):
#   docker build -f compose/Dockerfile --target agent  -t zswarm-agent .
#   docker build -f compose/Dockerfile --target world  -t zswarm-world .
#   docker build -f compose/Dockerfile --target report -t zswarm-report .
# agent: the flocking brain and the router, no PyBullet, no rerun, no matplotlib (an agent
# needs none of them); world: physics, sensors, the radio medium and the recorder of the
# run (rerun-sdk: it writes recording.rrd, metrics.csv, summary.json; no matplotlib);
# report: the figures and report.md from a run folder (matplotlib; no PyBullet, no rerun).
# Health checks are a shell test of the heartbeat file each process touches while its
# Zenoh session is linked and its token declared (zswarm.heartbeat): no interpreter per probe.
# Layers: the dependencies (from pyproject.toml alone), then the zswarm wheel (built once, in
# its own stage), then the OCI labels: a code change rebuilds the wheel and the layers after it.
# provenance, from the build (docs/deploy.md): --build-arg REVISION="$(git rev-parse HEAD)" etc.;
# the defaults here, declared once; each image stamps them after its installs, so a new
# revision rebuilds no installed layer (a LABEL before them would: every commit a reinstall)
ARG REVISION=unknown
ARG VERSION=unknown
ARG SOURCE=unknown
# the source alone: every folder pyproject.toml's package-dir maps into zswarm (tests/test_deploy.py checks)
FROM scratch AS source
COPY pyproject.toml README.md /src/
COPY base /src/base
COPY wire /src/wire
COPY config /src/config
COPY ros2 /src/ros2
COPY sensors /src/sensors
COPY world /src/world
COPY agent /src/agent
COPY results /src/results
COPY launch /src/launch
COPY env /src/env
COPY compose /src/compose
COPY cli /src/cli

# dependencies first, from pyproject.toml alone: a change of the source reuses their layers
FROM python:3.11-slim AS deps
ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    OPENBLAS_NUM_THREADS=1 \
    ZSWARM_HEARTBEAT=/tmp/zswarm.heartbeat
RUN useradd --create-home --uid 10001 zswarm && mkdir /runs && chown zswarm /runs
WORKDIR /deps
COPY pyproject.toml ./
# deps.py [all|nobullet] EXTRA...: pip install the project's dependencies as pyproject.toml
# lists them, with or without PyBullet, plus the extras named
RUN printf '%s\n' \
    'import subprocess, sys, tomllib' \
    'p = tomllib.load(open("/deps/pyproject.toml", "rb"))["project"]' \
    'keep_bullet, extras = sys.argv[1] == "all", sys.argv[2:]' \
    'deps = [d for d in p["dependencies"] if keep_bullet or not d.lower().startswith("pybullet")]' \
    'deps += [d for e in extras for d in p["optional-dependencies"][e]]' \
    'subprocess.check_call([sys.executable, "-m", "pip", "install", *deps])' > deps.py

# the zswarm wheel, built once for the three images: its build backend (pyproject.toml's
# build-system) installed before the source comes in, so a code change rebuilds only the
# wheel, with nothing downloaded (pip install /src did both each time: 21-53 s)
FROM deps AS wheel
RUN python -c 'import tomllib; print(*tomllib.load(open("pyproject.toml", "rb"))["build-system"]["requires"], sep="\n")' \
        > build-requires.txt \
    && pip install --requirement build-requires.txt "wheel>=0.38"
COPY --from=source /src /src
RUN pip wheel --no-deps --no-build-isolation --wheel-dir /wheel /src

FROM deps AS agent
RUN python deps.py nobullet
COPY --from=wheel /wheel /wheel
RUN pip install --no-deps /wheel/*.whl && rm -rf /wheel
ARG REVISION
ARG VERSION
ARG SOURCE
LABEL org.opencontainers.image.revision=$REVISION \
      org.opencontainers.image.version=$VERSION \
      org.opencontainers.image.source=$SOURCE \
      org.opencontainers.image.title=zswarm-agent
WORKDIR /home/zswarm
USER 10001
HEALTHCHECK --interval=10s --timeout=3s --start-period=30s --retries=3 \
    CMD ["sh", "-c", "test \"$(( $(date +%s) - $(stat -c %Y /tmp/zswarm.heartbeat 2>/dev/null || echo 0) ))\" -lt 15"]
ENTRYPOINT ["python", "-m", "zswarm.agent"]

FROM deps AS world
RUN python deps.py all record
COPY --from=wheel /wheel /wheel
RUN pip install --no-deps /wheel/*.whl && rm -rf /wheel
ARG REVISION
ARG VERSION
ARG SOURCE
LABEL org.opencontainers.image.revision=$REVISION \
      org.opencontainers.image.version=$VERSION \
      org.opencontainers.image.source=$SOURCE \
      org.opencontainers.image.title=zswarm-world
WORKDIR /home/zswarm
USER 10001
HEALTHCHECK --interval=10s --timeout=3s --start-period=120s --retries=3 \
    CMD ["sh", "-c", "test \"$(( $(date +%s) - $(stat -c %Y /tmp/zswarm.heartbeat 2>/dev/null || echo 0) ))\" -lt 15"]
ENTRYPOINT ["zswarm", "world"]

FROM deps AS report
RUN python deps.py nobullet report
COPY --from=wheel /wheel /wheel
RUN pip install --no-deps /wheel/*.whl && rm -rf /wheel
ARG REVISION
ARG VERSION
ARG SOURCE
LABEL org.opencontainers.image.revision=$REVISION \
      org.opencontainers.image.version=$VERSION \
      org.opencontainers.image.source=$SOURCE \
      org.opencontainers.image.title=zswarm-report
WORKDIR /home/zswarm
USER 10001
ENTRYPOINT ["zswarm", "report"]
