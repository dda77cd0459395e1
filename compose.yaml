# One container per Shoal process, all joined through one Zenoh router (docs/deployment.md).
# Docker is not needed to run this topology: `shoal run --router` starts the same processes
# connected to an in-process Python router. Every Shoal service is the same `shoal` entry point;
# tests/test_compose.py checks that each command parses with the real CLI.
#
#   mkdir -p runs   # then, so that ./runs and the secrets stay yours and readable:
#   SHOAL_UID=$(id -u) SHOAL_GID=$(id -g) docker compose up --build --abort-on-container-exit
#
# runs scenarios/default.toml like `shoal run`: the recording in ./runs/compose/run.mcap, and
# ./runs/compose/summary.json from the one-shot `summary` service once the world and every
# vehicle have ended; the summary's exit ends `up` and stops every container. The world and the
# vehicles are not attached (their ends must not stop the others before the summary):
# `docker compose logs -f world` follows the world. If the world or a vehicle fails, compose
# says so and leaves the rest running: `docker compose down`.
#
# Live: Foxglove at ws://127.0.0.1:8765 (service `foxglove`, published on the host's loopback
# only: its pause/resume services hold the fleet), a ground station on the host's UDP 14550
# (service `bridge`: `mavproxy.py --master=udpin:0.0.0.0:14550`). The world waits for both, the
# recorder and the supervisor before tick 0, as `shoal run --mavlink URL --foxglove` does.
#
# Security (docs/faults.md): the router authenticates every service (Zenoh usrpwd) and applies
# the access control in deploy/zenohd.json5 (each vehicle puts only on its own keys and declares
# only its own liveliness token, only the world puts the clock, only the supervisor priorities).
# The router alone reads the dictionary (secret shoal_credentials, ./secrets/credentials: one
# `user:password` line for each of world, supervisor, recorder, launcher, bridge, foxglove,
# agent-1..3); each service gets only its own password (secret <user>,
# ./secrets/<user>.password), as under `shoal run`. E.g.
#   for u in world supervisor recorder launcher bridge foxglove agent-1 agent-2 agent-3; do
#     p=$(openssl rand -base64 18); echo "$u:$p" >> secrets/credentials
#     echo "$p" > secrets/$u.password; done; chmod 600 secrets/*
# Never commit them (secrets/ is in .gitignore). compose's summary.json lacks what only the
# launcher of `shoal run` knows (`processes` is [], `wall_time_s` null) and the counters of the
# recorder, the supervisor and the bridges, which stop after it (docs/deployment.md).
# Containers run unprivileged: as SHOAL_UID:SHOAL_GID, else the image's user `shoal` (10001).

name: shoal

x-shoal: &shoal
  image: shoal:latest
  build: .
  user: "${SHOAL_UID:-10001}:${SHOAL_GID:-10001}"
  depends_on: [zenoh]
  volumes:
    - ./scenarios:/scenarios:ro
    - ./runs:/runs

services:
  zenoh:
    # The router. Use the 1.x release of the eclipse-zenoh wheel in pyproject.toml.
    image: eclipse/zenoh:1.10.2
    command: ["--config", "/deploy/zenohd.json5"]
    volumes: ["./deploy:/deploy:ro"]
    secrets: [shoal_credentials]
    ports: ["7447:7447"]

  world:
    <<: *shoal
    command: [shoal, world, --run, compose, --scenario, /scenarios/default.toml,
              --run-dir, /runs/compose, --zenoh-mode, client, --connect, "tcp/zenoh:7447",
              --wait-for, recorder/0, --wait-for, supervisor/0, --wait-for, bridge/mavlink,
              --wait-for, bridge/foxglove,
              --zenoh-user, world, --zenoh-password-file, /run/secrets/world]
    secrets: [world]
    attach: false  # its end must not stop the fleet before the summary

  supervisor:
    <<: *shoal
    command: [shoal, supervisor, --run, compose, --scenario, /scenarios/default.toml,
              --run-dir, /runs/compose, --zenoh-mode, client, --connect, "tcp/zenoh:7447",
              --zenoh-user, supervisor, --zenoh-password-file, /run/secrets/supervisor]
    secrets: [supervisor]

  recorder:
    <<: *shoal
    command: [shoal, recorder, --run, compose, --scenario, /scenarios/default.toml,
              --run-dir, /runs/compose, --zenoh-mode, client, --connect, "tcp/zenoh:7447",
              --zenoh-user, recorder, --zenoh-password-file, /run/secrets/recorder]
    secrets: [recorder]

  bridge:
    <<: *shoal
    extra_hosts: ["host.docker.internal:host-gateway"]
    command: [shoal, bridge, mavlink, --out, "udpout:host.docker.internal:14550",
              --run, compose, --scenario, /scenarios/default.toml, --run-dir, /runs/compose,
              --zenoh-mode, client, --connect, "tcp/zenoh:7447",
              --zenoh-user, bridge, --zenoh-password-file, /run/secrets/bridge]
    secrets: [bridge]

  foxglove:
    <<: *shoal
    ports: ["127.0.0.1:8765:8765"]
    command: [shoal, bridge, foxglove, --port, "8765", --host, 0.0.0.0,
              --run, compose, --scenario, /scenarios/default.toml, --run-dir, /runs/compose,
              --zenoh-mode, client, --connect, "tcp/zenoh:7447",
              --zenoh-user, foxglove, --zenoh-password-file, /run/secrets/foxglove]
    secrets: [foxglove]

  vehicle-1:
    <<: *shoal
    command: [shoal, agent, --id, "1", --run, compose, --scenario, /scenarios/default.toml,
              --run-dir, /runs/compose, --zenoh-mode, client, --connect, "tcp/zenoh:7447",
              --zenoh-user, agent-1, --zenoh-password-file, /run/secrets/agent-1]
    secrets: [agent-1]
    attach: false

  vehicle-2:
    <<: *shoal
    command: [shoal, agent, --id, "2", --run, compose, --scenario, /scenarios/default.toml,
              --run-dir, /runs/compose, --zenoh-mode, client, --connect, "tcp/zenoh:7447",
              --zenoh-user, agent-2, --zenoh-password-file, /run/secrets/agent-2]
    secrets: [agent-2]
    attach: false

  vehicle-3:
    <<: *shoal
    command: [shoal, agent, --id, "3", --run, compose, --scenario, /scenarios/default.toml,
              --run-dir, /runs/compose, --zenoh-mode, client, --connect, "tcp/zenoh:7447",
              --zenoh-user, agent-3, --zenoh-password-file, /run/secrets/agent-3]
    secrets: [agent-3]
    attach: false

  summary:
    # `shoal summary` once the world and every vehicle have ended: RUN_DIR/summary.json from
    # their stats/ and series/, like the launcher of `shoal run` writes at the end
    <<: *shoal
    depends_on:
      world: {condition: service_completed_successfully}
      vehicle-1: {condition: service_completed_successfully}
      vehicle-2: {condition: service_completed_successfully}
      vehicle-3: {condition: service_completed_successfully}
    command: [shoal, summary, /runs/compose, --scenario, /scenarios/default.toml]

secrets:  # not in the repository (secrets/ is in .gitignore)
  shoal_credentials:
    file: ./secrets/credentials  # user:password lines: the router's dictionary only
  world:
    file: ./secrets/world.password
  supervisor:
    file: ./secrets/supervisor.password
  recorder:
    file: ./secrets/recorder.password
  bridge:
    file: ./secrets/bridge.password
  foxglove:
    file: ./secrets/foxglove.password
  agent-1:
    file: ./secrets/agent-1.password
  agent-2:
    file: ./secrets/agent-2.password
  agent-3:
    file: ./secrets/agent-3.password
