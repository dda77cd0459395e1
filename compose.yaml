# One container per Shoal process, all joined through one Zenoh router (docs/deployment.md).
# Docker is not needed to run this topology: `shoal run --router` starts the same processes
# connected to an in-process Python router. Every Shoal service is the same `shoal` entry point;
# tests/test_compose.py checks that each command parses with the real CLI.
#
#   docker compose up --build            # runs scenarios/default.toml, recording in ./runs/compose
#
# Security (docs/faults.md): the router authenticates every service (Zenoh usrpwd) and applies
# the access control in deploy/zenohd.json5 (each vehicle puts only on its own keys, only the
# world puts the clock (with the vehicle states), only the supervisor priorities). Credentials are the secret
# shoal_credentials, read from ./secrets/credentials: one `user:password` line for each of
# world, supervisor, recorder, launcher, bridge, agent-1, agent-2, agent-3. Create it yourself
# (e.g. `for u in ...; do echo "$u:$(openssl rand -base64 18)"; done > secrets/credentials`,
# chmod 600); never commit it (secrets/ is in .gitignore).
#   mavproxy.py --master=udpin:0.0.0.0:14550   # on the host, to watch the fleet

name: shoal

x-shoal: &shoal
  image: shoal:latest
  build: .
  depends_on: [zenoh]
  volumes:
    - ./scenarios:/scenarios:ro
    - ./runs:/runs
  secrets: [shoal_credentials]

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
              --zenoh-user, world, --zenoh-password-file, /run/secrets/shoal_credentials]

  supervisor:
    <<: *shoal
    command: [shoal, supervisor, --run, compose, --scenario, /scenarios/default.toml,
              --run-dir, /runs/compose, --zenoh-mode, client, --connect, "tcp/zenoh:7447",
              --zenoh-user, supervisor, --zenoh-password-file, /run/secrets/shoal_credentials]

  recorder:
    <<: *shoal
    command: [shoal, recorder, --run, compose, --scenario, /scenarios/default.toml,
              --run-dir, /runs/compose, --zenoh-mode, client, --connect, "tcp/zenoh:7447",
              --zenoh-user, recorder, --zenoh-password-file, /run/secrets/shoal_credentials]

  bridge:
    <<: *shoal
    extra_hosts: ["host.docker.internal:host-gateway"]
    command: [shoal, bridge, mavlink, --out, "udpout:host.docker.internal:14550",
              --run, compose, --scenario, /scenarios/default.toml, --run-dir, /runs/compose,
              --zenoh-mode, client, --connect, "tcp/zenoh:7447",
              --zenoh-user, bridge, --zenoh-password-file, /run/secrets/shoal_credentials]

  vehicle-1:
    <<: *shoal
    command: [shoal, agent, --id, "1", --run, compose, --scenario, /scenarios/default.toml,
              --run-dir, /runs/compose, --zenoh-mode, client, --connect, "tcp/zenoh:7447",
              --zenoh-user, agent-1, --zenoh-password-file, /run/secrets/shoal_credentials]

  vehicle-2:
    <<: *shoal
    command: [shoal, agent, --id, "2", --run, compose, --scenario, /scenarios/default.toml,
              --run-dir, /runs/compose, --zenoh-mode, client, --connect, "tcp/zenoh:7447",
              --zenoh-user, agent-2, --zenoh-password-file, /run/secrets/shoal_credentials]

  vehicle-3:
    <<: *shoal
    command: [shoal, agent, --id, "3", --run, compose, --scenario, /scenarios/default.toml,
              --run-dir, /runs/compose, --zenoh-mode, client, --connect, "tcp/zenoh:7447",
              --zenoh-user, agent-3, --zenoh-password-file, /run/secrets/shoal_credentials]

secrets:
  shoal_credentials:
    file: ./secrets/credentials  # user:password lines; not in the repository
