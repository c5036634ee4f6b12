# zswarm swarm of 9 UAVs, run desert9 (gnss, 3d, lockstep).
# Written by zswarm compose, with scenario.json beside it (the world's config).
# docker compose -f THIS up    |    docker stack deploy -c THIS zswarm
name: "zswarm-desert9"
services:
  router:
    image: "zswarm-agent:latest"
    build:
      context: ".."
      dockerfile: "compose/Dockerfile"
      target: "agent"
    entrypoint:
      - "zswarm"
      - "router"
      - "--listen"
      - "tcp/0.0.0.0:7447"
    healthcheck:
      test:
        - "CMD"
        - "python"
        - "-c"
        - "import socket; socket.create_connection(('127.0.0.1', 7447), 2)"
      interval: "5s"
      timeout: "3s"
      retries: 10
    restart: "unless-stopped"
    deploy:
      restart_policy:
        condition: "any"
        delay: "2s"
        max_attempts: 5
  world:
    image: "zswarm-world:latest"
    build:
      context: ".."
      dockerfile: "compose/Dockerfile"
      target: "world"
    command:
      - "--scenario"
      - "/etc/zswarm/scenario.json"
      - "--out"
      - "/runs/desert9"
    environment:
      ZSWARM_RUN: "desert9"
      ZSWARM_CONNECT: "tcp/router:7447"
    configs:
      - source: "scenario"
        target: "/etc/zswarm/scenario.json"
    volumes:
      - "runs:/runs"
    depends_on:
      router:
        condition: "service_healthy"
    restart: "on-failure"
    deploy:
      restart_policy:
        condition: "on-failure"
        delay: "2s"
        max_attempts: 5
  agent-0:
    image: "zswarm-agent:latest"
    build:
      context: ".."
      dockerfile: "compose/Dockerfile"
      target: "agent"
    hostname: "agent-0"
    environment:
      ZSWARM_RUN: "desert9"
      ZSWARM_CONNECT: "tcp/router:7447"
      ZSWARM_AGENT_ID: "0"
    depends_on:
      router:
        condition: "service_healthy"
    restart: "on-failure"
    deploy:
      restart_policy:
        condition: "on-failure"
        delay: "2s"
        max_attempts: 5
      resources:
        limits:
          memory: "128M"
  agent-1:
    image: "zswarm-agent:latest"
    build:
      context: ".."
      dockerfile: "compose/Dockerfile"
      target: "agent"
    hostname: "agent-1"
    environment:
      ZSWARM_RUN: "desert9"
      ZSWARM_CONNECT: "tcp/router:7447"
      ZSWARM_AGENT_ID: "1"
    depends_on:
      router:
        condition: "service_healthy"
    restart: "on-failure"
    deploy:
      restart_policy:
        condition: "on-failure"
        delay: "2s"
        max_attempts: 5
      resources:
        limits:
          memory: "128M"
  agent-2:
    image: "zswarm-agent:latest"
    build:
      context: ".."
      dockerfile: "compose/Dockerfile"
      target: "agent"
    hostname: "agent-2"
    environment:
      ZSWARM_RUN: "desert9"
      ZSWARM_CONNECT: "tcp/router:7447"
      ZSWARM_AGENT_ID: "2"
    depends_on:
      router:
        condition: "service_healthy"
    restart: "on-failure"
    deploy:
      restart_policy:
        condition: "on-failure"
        delay: "2s"
        max_attempts: 5
      resources:
        limits:
          memory: "128M"
  agent-3:
    image: "zswarm-agent:latest"
    build:
      context: ".."
      dockerfile: "compose/Dockerfile"
      target: "agent"
    hostname: "agent-3"
    environment:
      ZSWARM_RUN: "desert9"
      ZSWARM_CONNECT: "tcp/router:7447"
      ZSWARM_AGENT_ID: "3"
    depends_on:
      router:
        condition: "service_healthy"
    restart: "on-failure"
    deploy:
      restart_policy:
        condition: "on-failure"
        delay: "2s"
        max_attempts: 5
      resources:
        limits:
          memory: "128M"
  agent-4:
    image: "zswarm-agent:latest"
    build:
      context: ".."
      dockerfile: "compose/Dockerfile"
      target: "agent"
    hostname: "agent-4"
    environment:
      ZSWARM_RUN: "desert9"
      ZSWARM_CONNECT: "tcp/router:7447"
      ZSWARM_AGENT_ID: "4"
    depends_on:
      router:
        condition: "service_healthy"
    restart: "on-failure"
    deploy:
      restart_policy:
        condition: "on-failure"
        delay: "2s"
        max_attempts: 5
      resources:
        limits:
          memory: "128M"
  agent-5:
    image: "zswarm-agent:latest"
    build:
      context: ".."
      dockerfile: "compose/Dockerfile"
      target: "agent"
    hostname: "agent-5"
    environment:
      ZSWARM_RUN: "desert9"
      ZSWARM_CONNECT: "tcp/router:7447"
      ZSWARM_AGENT_ID: "5"
    depends_on:
      router:
        condition: "service_healthy"
    restart: "on-failure"
    deploy:
      restart_policy:
        condition: "on-failure"
        delay: "2s"
        max_attempts: 5
      resources:
        limits:
          memory: "128M"
  agent-6:
    image: "zswarm-agent:latest"
    build:
      context: ".."
      dockerfile: "compose/Dockerfile"
      target: "agent"
    hostname: "agent-6"
    environment:
      ZSWARM_RUN: "desert9"
      ZSWARM_CONNECT: "tcp/router:7447"
      ZSWARM_AGENT_ID: "6"
    depends_on:
      router:
        condition: "service_healthy"
    restart: "on-failure"
    deploy:
      restart_policy:
        condition: "on-failure"
        delay: "2s"
        max_attempts: 5
      resources:
        limits:
          memory: "128M"
  agent-7:
    image: "zswarm-agent:latest"
    build:
      context: ".."
      dockerfile: "compose/Dockerfile"
      target: "agent"
    hostname: "agent-7"
    environment:
      ZSWARM_RUN: "desert9"
      ZSWARM_CONNECT: "tcp/router:7447"
      ZSWARM_AGENT_ID: "7"
    depends_on:
      router:
        condition: "service_healthy"
    restart: "on-failure"
    deploy:
      restart_policy:
        condition: "on-failure"
        delay: "2s"
        max_attempts: 5
      resources:
        limits:
          memory: "128M"
  agent-8:
    image: "zswarm-agent:latest"
    build:
      context: ".."
      dockerfile: "compose/Dockerfile"
      target: "agent"
    hostname: "agent-8"
    environment:
      ZSWARM_RUN: "desert9"
      ZSWARM_CONNECT: "tcp/router:7447"
      ZSWARM_AGENT_ID: "8"
    depends_on:
      router:
        condition: "service_healthy"
    restart: "on-failure"
    deploy:
      restart_policy:
        condition: "on-failure"
        delay: "2s"
        max_attempts: 5
      resources:
        limits:
          memory: "128M"
  report:
    image: "zswarm-world:latest"
    entrypoint:
      - "zswarm"
      - "report"
      - "/runs/desert9"
    volumes:
      - "runs:/runs"
    depends_on:
      world:
        condition: "service_completed_successfully"
    restart: "no"
    deploy:
      restart_policy:
        condition: "none"
        delay: "2s"
        max_attempts: 5
volumes:
  runs: {}
configs:
  scenario:
    file: "./scenario.json"
