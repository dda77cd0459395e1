# One container per Shoal process, all joined through one Zenoh router (docs/deployment.md).
# Docker is not needed to run this topology: `shoal run --router` starts the same processes
# connected to an in-process Python router. Every Shoal service is the same `shoal` entry point;
# tests/test_compose.py checks that each command parses with the real CLI.
#
#   docker compose up --build            # runs scenarios/default.toml, recording in ./runs/compose
#   mavproxy.py --master=udpin:0.0.0.0:14550   # on the host, to watch the fleet

name: shoal

x-shoal: &shoal
  image: shoal:latest
  build: .
  depends_on: [zenoh]
  volumes:
    - ./scenarios:/scenarios:ro
    - ./runs:/runs

services:
  zenoh:
    # The router. Use the 1.x release of the eclipse-zenoh wheel in pyproject.toml.
    image: eclipse/zenoh:1.10.2
    command: ["--listen", "tcp/0.0.0.0:7447", "--no-multicast-scouting"]
    ports: ["7447:7447"]

  world:
    <<: *shoal
    command: [shoal, world, --run, compose, --scenario, /scenarios/default.toml,
              --run-dir, /runs/compose, --zenoh-mode, client, --connect, "tcp/zenoh:7447"]

  supervisor:
    <<: *shoal
    command: [shoal, supervisor, --run, compose, --scenario, /scenarios/default.toml,
              --run-dir, /runs/compose, --zenoh-mode, client, --connect, "tcp/zenoh:7447"]

  recorder:
    <<: *shoal
    command: [shoal, recorder, --run, compose, --scenario, /scenarios/default.toml,
              --run-dir, /runs/compose, --zenoh-mode, client, --connect, "tcp/zenoh:7447"]

  bridge:
    <<: *shoal
    extra_hosts: ["host.docker.internal:host-gateway"]
    command: [shoal, bridge, mavlink, --out, "udpout:host.docker.internal:14550",
              --run, compose, --scenario, /scenarios/default.toml, --run-dir, /runs/compose,
              --zenoh-mode, client, --connect, "tcp/zenoh:7447"]

  vehicle-1:
    <<: *shoal
    command: [shoal, agent, --id, "1", --run, compose, --scenario, /scenarios/default.toml,
              --run-dir, /runs/compose, --zenoh-mode, client, --connect, "tcp/zenoh:7447"]

  vehicle-2:
    <<: *shoal
    command: [shoal, agent, --id, "2", --run, compose, --scenario, /scenarios/default.toml,
              --run-dir, /runs/compose, --zenoh-mode, client, --connect, "tcp/zenoh:7447"]

  vehicle-3:
    <<: *shoal
    command: [shoal, agent, --id, "3", --run, compose, --scenario, /scenarios/default.toml,
              --run-dir, /runs/compose, --zenoh-mode, client, --connect, "tcp/zenoh:7447"]
