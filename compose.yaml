# The handmap service graph. One source of truth for two ways of running it:
#   docker compose up                  containers, one per service (see Dockerfile), or spread over several hosts
#   handmap up                         the same services as local processes, everything on loopback
# `handmap up` reads this file: each service's command, environment (with ${VAR:-default} interpolation),
# depends_on, restart policy and profiles. Hosts named after services (tcp/router:7447) and 0.0.0.0 become
# 127.0.0.1 for local processes.
#
# Default graph: router, source, recorder, metrics logger, and a mapper and a simulator for allegro. Other
# target hands are profiles:
#   handmap up --hand dlr_hit2 --hand ubhand4     or     docker compose --profile all-hands up
# Settings: HANDMAP_SESSION, HANDMAP_SCENARIO (tip_to_tip, sphere, cylinder, open_close, random),
# HANDMAP_RATE (source frames/s), HANDMAP_MODE (joint, cartesian, distance, workspace), HANDMAP_ROUTER_PORT;
# keypoint input (instead of the glove emulator): HANDMAP_INPUT (FILE.npy, FILE.npz, VIDEO, camera:N, zenoh),
# HANDMAP_INPUT_SIDE (left, right), HANDMAP_INPUT_RATE, HANDMAP_INPUT_FILTER (on, off), HANDMAP_HAND_MODEL (a
# path the source can read: in a container, mount it).

name: handmap

x-image: &image
  image: handmap:latest
  build: .
  entrypoint: ["handmap"]
  init: true
  stop_signal: SIGTERM
  stop_grace_period: 5s

x-peer-env: &peer-env
  HANDMAP_SESSION: ${HANDMAP_SESSION:-default}
  HANDMAP_CONNECT: tcp/router:${HANDMAP_ROUTER_PORT:-7447}
  HANDMAP_LISTEN: tcp/0.0.0.0:0

services:
  router:
    <<: *image
    command: ["router"]
    environment:
      HANDMAP_SESSION: ${HANDMAP_SESSION:-default}
      HANDMAP_LISTEN: tcp/0.0.0.0:${HANDMAP_ROUTER_PORT:-7447}
    ports: ["127.0.0.1:${HANDMAP_ROUTER_PORT:-7447}:${HANDMAP_ROUTER_PORT:-7447}"]
    restart: always

  source:
    <<: *image
    command: ["source"]
    environment:
      <<: *peer-env
      HANDMAP_SCENARIO: ${HANDMAP_SCENARIO:-tip_to_tip}
      HANDMAP_RATE: ${HANDMAP_RATE:-500}
      HANDMAP_PAUSED: ${HANDMAP_PAUSED:-0}
      HANDMAP_INPUT: ${HANDMAP_INPUT:-}
      HANDMAP_INPUT_SIDE: ${HANDMAP_INPUT_SIDE:-right}
      HANDMAP_INPUT_RATE: ${HANDMAP_INPUT_RATE:-}
      HANDMAP_INPUT_FILTER: ${HANDMAP_INPUT_FILTER:-}
      HANDMAP_HAND_MODEL: ${HANDMAP_HAND_MODEL:-}
    depends_on: [router]
    restart: always

  recorder:
    <<: *image
    command: ["recorder"]
    environment:
      <<: *peer-env
      HANDMAP_OUT_DIR: ${HANDMAP_OUT_DIR:-}
      HANDMAP_RUN_META: ${HANDMAP_RUN_META:-}
    volumes: ["./recordings:/app/recordings"]
    depends_on: [router]
    restart: always

  metrics:
    <<: *image
    command: ["metrics"]
    environment:
      <<: *peer-env
      HANDMAP_OUT_DIR: ${HANDMAP_OUT_DIR:-}
      HANDMAP_RATE: ${HANDMAP_RATE:-500}
      HANDMAP_HANDS: ${HANDMAP_HANDS:-allegro}
    volumes: ["./recordings:/app/recordings"]
    depends_on: [router]
    restart: always

  mapper-allegro:
    <<: *image
    command: ["mapper", "--hand", "allegro"]
    environment:
      <<: *peer-env
      HANDMAP_MODE: ${HANDMAP_MODE:-workspace}
    labels: { org.handmap.hand: allegro }
    volumes: ["cache:/cache"]
    depends_on: [router]
    restart: always

  sim-allegro:
    <<: *image
    command: ["sim", "--hand", "allegro"]
    environment:
      <<: *peer-env
      HANDMAP_SCENARIO: ${HANDMAP_SCENARIO:-tip_to_tip}
    labels: { org.handmap.hand: allegro }
    volumes: ["cache:/cache"]
    depends_on: [router]
    restart: always

  mapper-dlr_hit2:
    <<: *image
    command: ["mapper", "--hand", "dlr_hit2"]
    environment:
      <<: *peer-env
      HANDMAP_MODE: ${HANDMAP_MODE:-workspace}
    labels: { org.handmap.hand: dlr_hit2 }
    profiles: ["dlr_hit2", "all-hands"]
    volumes: ["cache:/cache"]
    depends_on: [router]
    restart: always

  sim-dlr_hit2:
    <<: *image
    command: ["sim", "--hand", "dlr_hit2"]
    environment:
      <<: *peer-env
      HANDMAP_SCENARIO: ${HANDMAP_SCENARIO:-tip_to_tip}
    labels: { org.handmap.hand: dlr_hit2 }
    profiles: ["dlr_hit2", "all-hands"]
    volumes: ["cache:/cache"]
    depends_on: [router]
    restart: always

  mapper-ubhand4:
    <<: *image
    command: ["mapper", "--hand", "ubhand4"]
    environment:
      <<: *peer-env
      HANDMAP_MODE: ${HANDMAP_MODE:-workspace}
    labels: { org.handmap.hand: ubhand4 }
    profiles: ["ubhand4", "all-hands"]
    volumes: ["cache:/cache"]
    depends_on: [router]
    restart: always

  sim-ubhand4:
    <<: *image
    command: ["sim", "--hand", "ubhand4"]
    environment:
      <<: *peer-env
      HANDMAP_SCENARIO: ${HANDMAP_SCENARIO:-tip_to_tip}
    labels: { org.handmap.hand: ubhand4 }
    profiles: ["ubhand4", "all-hands"]
    volumes: ["cache:/cache"]
    depends_on: [router]
    restart: always

  mapper-three_finger:
    <<: *image
    command: ["mapper", "--hand", "three_finger"]
    environment:
      <<: *peer-env
      HANDMAP_MODE: ${HANDMAP_MODE:-workspace}
    labels: { org.handmap.hand: three_finger }
    profiles: ["three_finger", "all-hands"]
    volumes: ["cache:/cache"]
    depends_on: [router]
    restart: always

  sim-three_finger:
    <<: *image
    command: ["sim", "--hand", "three_finger"]
    environment:
      <<: *peer-env
      HANDMAP_SCENARIO: ${HANDMAP_SCENARIO:-tip_to_tip}
    labels: { org.handmap.hand: three_finger }
    profiles: ["three_finger", "all-hands"]
    volumes: ["cache:/cache"]
    depends_on: [router]
    restart: always

volumes:
  cache: {}
