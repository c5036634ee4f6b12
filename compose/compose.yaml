# zswarm swarm of 9 UAVs, run desert9 (gnss, 3d, lockstep).
# Written by zswarm compose, with scenario.json beside it (the world's config).
# podman-compose -f THIS up -d; podman wait zswarm-desert9_report_1    (the report's exit code: 0 the run ended
#   with its summary, 4 its world was lost; an agent container that dies does not stop the run; docs/deploy.md)
# podman-compose -f THIS up --abort-on-container-failure    (the first container that fails stops the whole run)
# docker compose -f THIS up -d    |    docker stack deploy -c THIS zswarm
name: "zswarm-desert9"
x-run-env: &run-env
  ZSWARM_RUN: "desert9"
  ZSWARM_CONNECT: "tcp/router:7447"
x-agent: &agent
  image: "zswarm-agent:latest"
  build:
    context: ".."
    dockerfile: "compose/Dockerfile"
    target: "agent"
  init: true
  depends_on:
    router:
      condition: "service_healthy"
  restart: "on-failure:5"
  deploy:
    restart_policy:
      condition: "on-failure"
      delay: "2s"
      max_attempts: 5
    resources:
      limits:
        memory: "160M"
services:
  router:
    image: "zswarm-agent:latest"
    build:
      context: ".."
      dockerfile: "compose/Dockerfile"
      target: "agent"
    init: true
    entrypoint:
      - "zswarm"
      - "router"
      - "--listen"
      - "tcp/0.0.0.0:7447"
      - "--exit-after-run"
      - "desert9"
    healthcheck:
      test:
        - "CMD-SHELL"
        - "test \"$(( $(date +%s) - $(stat -c %Y /tmp/zswarm.heartbeat 2>/dev/null || echo 0) ))\" -lt 15"
      interval: "5s"
      timeout: "3s"
      retries: 3
      start_period: "10s"
    restart: "on-failure"
    deploy:
      restart_policy:
        condition: "on-failure"
        delay: "2s"
        max_attempts: 5
      resources:
        limits:
          memory: "256M"
  world:
    image: "zswarm-world:latest"
    build:
      context: ".."
      dockerfile: "compose/Dockerfile"
      target: "world"
    init: true
    command:
      - "--scenario"
      - "/etc/zswarm/scenario.json"
      - "--out"
      - "/runs/desert9"
    environment: *run-env
    volumes:
      - "./scenario.json:/etc/zswarm/scenario.json:ro"
      - "./runs:/runs"
    depends_on:
      router:
        condition: "service_healthy"
    restart: "on-failure:5"
    deploy:
      restart_policy:
        condition: "on-failure"
        delay: "2s"
        max_attempts: 5
      resources:
        limits:
          memory: "1G"
  agent-0:
    <<: *agent
    hostname: "agent-0"
    environment:
      <<: *run-env
      ZSWARM_AGENT_ID: "0"
  agent-1:
    <<: *agent
    hostname: "agent-1"
    environment:
      <<: *run-env
      ZSWARM_AGENT_ID: "1"
  agent-2:
    <<: *agent
    hostname: "agent-2"
    environment:
      <<: *run-env
      ZSWARM_AGENT_ID: "2"
  agent-3:
    <<: *agent
    hostname: "agent-3"
    environment:
      <<: *run-env
      ZSWARM_AGENT_ID: "3"
  agent-4:
    <<: *agent
    hostname: "agent-4"
    environment:
      <<: *run-env
      ZSWARM_AGENT_ID: "4"
  agent-5:
    <<: *agent
    hostname: "agent-5"
    environment:
      <<: *run-env
      ZSWARM_AGENT_ID: "5"
  agent-6:
    <<: *agent
    hostname: "agent-6"
    environment:
      <<: *run-env
      ZSWARM_AGENT_ID: "6"
  agent-7:
    <<: *agent
    hostname: "agent-7"
    environment:
      <<: *run-env
      ZSWARM_AGENT_ID: "7"
  agent-8:
    <<: *agent
    hostname: "agent-8"
    environment:
      <<: *run-env
      ZSWARM_AGENT_ID: "8"
  report:
    image: "zswarm-report:latest"
    build:
      context: ".."
      dockerfile: "compose/Dockerfile"
      target: "report"
    init: true
    entrypoint:
      - "zswarm"
      - "report"
      - "/runs/desert9"
      - "--wait"
      - "3600"
    environment: *run-env
    volumes:
      - "./runs:/runs"
    restart: "no"
    deploy:
      restart_policy:
        condition: "none"
        delay: "2s"
        max_attempts: 5
      resources:
        limits:
          memory: "1G"
