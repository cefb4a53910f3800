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
#
# Per-hand services. `x-handmap-hand-services` below describes a hand's services (a mapper and a simulator) once,
# as a template: `{hand}` is what the services get as --hand (a name, or a hand folder's absolute path) and
# `{hand_id}` the id in the service names. `handmap up/run --hand H` uses the concrete services labelled
# org.handmap.hand: H if there are some (the built-in hands, below), else instantiates the template for H; so any
# hand, by name (built-in or on HANDMAP_HANDS_PATH) or by path, runs with no edit here:
#   handmap run --hand ./my_hand
# docker compose does not read the template (an extension field); it runs the concrete services. Each is one
# template instance written out: `<<: *mapper` / `<<: *sim` plus the hand's command, label and profiles (a test
# checks that they agree with the template). To add a hand for docker compose, copy the two blocks of a built-in
# hand, put your hand's name in them, and make the hand folder visible in the containers, e.g.
#   volumes: ["cache:/cache", "./my_hand:/app/hands/my_hand:ro"]
# (or mount a folder of hands and set HANDMAP_HANDS_PATH to it), in both services.
# Settings: HANDMAP_SESSION, HANDMAP_SCENARIO (tip_to_tip, sphere, cylinder, open_close, random),
# HANDMAP_RATE (source frames/s), HANDMAP_PLAY_SECONDS (play the scenario this long, then stop; empty: until
# stopped), HANDMAP_REQUESTED_RATE (the rate the metrics judge the PH stream by, 0: none; else HANDMAP_RATE),
# HANDMAP_MODE (joint, cartesian, distance, workspace), HANDMAP_ROUTER_PORT,
# HANDMAP_HAND_RATES (hands mapped below the source's rate, e.g. dlr_hit2=250,ubhand4=250);
# HANDMAP_SIDES (the primary hands the source drives: right, left or left,right), HANDMAP_HAND_SIDES (the primary
# hand's side each hand follows, e.g. allegro=right,shadow_left=left; a hand not in it: its own side), and
# HANDMAP_SCENARIO per side (right=tip_to_tip,left=open_close);
# keypoint input (instead of the glove emulator): HANDMAP_INPUT (FILE.npy, FILE.npz, left=A.npz;right=B.npz, VIDEO,
# camera:N, zenoh), HANDMAP_INPUT_SIDE (left, right; default: the PH side of a one-hand session),
# HANDMAP_INPUT_RATE, HANDMAP_INPUT_FILTER (on, off), HANDMAP_HAND_MODEL (a
# path the source can read: in a container, mount it), HANDMAP_PINCH_CALIBRATION (a keypoint file of the person
# pinching each finger once).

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

x-mapper: &mapper
  <<: *image
  environment:
    <<: *peer-env
    HANDMAP_MODE: ${HANDMAP_MODE:-workspace}
    HANDMAP_HAND_RATES: ${HANDMAP_HAND_RATES:-}
    HANDMAP_HAND_SIDES: ${HANDMAP_HAND_SIDES:-}
    HANDMAP_ROS2_KEYS: ${HANDMAP_ROS2_KEYS:-off}
    ROS_DOMAIN_ID: ${ROS_DOMAIN_ID:-0}
  volumes: ["cache:/cache"]
  depends_on: [router]
  restart: always
  # `handmap up/run` keep a second mapper process per hand started and idle, which takes over at once when the
  # live one dies (docs/graph.md, "Faults"); HANDMAP_STANDBY=0 saves its memory (about 150 MB) on a small machine.
  x-handmap-standby: ${HANDMAP_STANDBY:-1}

x-sim: &sim
  <<: *image
  environment:
    <<: *peer-env
    HANDMAP_SCENARIO: ${HANDMAP_SCENARIO:-tip_to_tip}
    HANDMAP_MODE: ${HANDMAP_MODE:-workspace}
    HANDMAP_RATE: ${HANDMAP_RATE:-500}
    HANDMAP_HAND_RATES: ${HANDMAP_HAND_RATES:-}
    HANDMAP_HAND_SIDES: ${HANDMAP_HAND_SIDES:-}
  volumes: ["cache:/cache"]
  depends_on: [router]
  restart: always

# The template of a hand's services, which the launcher instantiates per hand (see the top of this file).
x-handmap-hand-services:
  mapper-{hand_id}:
    <<: *mapper
    command: ["mapper", "--hand", "{hand}"]
    labels: { org.handmap.hand: "{hand}" }
  sim-{hand_id}:
    <<: *sim
    command: ["sim", "--hand", "{hand}"]
    labels: { org.handmap.hand: "{hand}" }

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
      HANDMAP_SIDES: ${HANDMAP_SIDES:-right}
      HANDMAP_HAND_SIDES: ${HANDMAP_HAND_SIDES:-}
      HANDMAP_RATE: ${HANDMAP_RATE:-500}
      HANDMAP_PAUSED: ${HANDMAP_PAUSED:-0}
      HANDMAP_PLAY_SECONDS: ${HANDMAP_PLAY_SECONDS:-}
      HANDMAP_INPUT: ${HANDMAP_INPUT:-}
      HANDMAP_INPUT_SIDE: ${HANDMAP_INPUT_SIDE:-}
      HANDMAP_INPUT_RATE: ${HANDMAP_INPUT_RATE:-}
      HANDMAP_INPUT_FILTER: ${HANDMAP_INPUT_FILTER:-}
      HANDMAP_HAND_MODEL: ${HANDMAP_HAND_MODEL:-}
      HANDMAP_PINCH_CALIBRATION: ${HANDMAP_PINCH_CALIBRATION:-}
    depends_on: [router]
    restart: always

  recorder:
    <<: *image
    command: ["recorder"]
    environment:
      <<: *peer-env
      HANDMAP_OUT_DIR: ${HANDMAP_OUT_DIR:-}
      HANDMAP_RUN_META: ${HANDMAP_RUN_META:-}
      HANDMAP_HANDS: ${HANDMAP_HANDS:-allegro}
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
      HANDMAP_REQUESTED_RATE: ${HANDMAP_REQUESTED_RATE:-}
      HANDMAP_HANDS: ${HANDMAP_HANDS:-allegro}
      HANDMAP_HAND_RATES: ${HANDMAP_HAND_RATES:-}
      HANDMAP_SIDES: ${HANDMAP_SIDES:-right}
      HANDMAP_HAND_SIDES: ${HANDMAP_HAND_SIDES:-}
      HANDMAP_MODE: ${HANDMAP_MODE:-workspace}
    volumes: ["./recordings:/app/recordings", "cache:/cache"]
    depends_on: [router]
    restart: always

  # The session on ROS 2 (services/ros2/README.md): `handmap run --ros2`, `handmap up --ros2`, or the profile
  # (docker compose --profile ros2 up). ROS 2 discovery between containers needs them on one network that carries
  # its multicast, e.g. `network_mode: host`.
  ros2:
    <<: *image
    command: ["ros2"]
    environment:
      <<: *peer-env
      HANDMAP_HANDS: ${HANDMAP_HANDS:-allegro}
      HANDMAP_RATE: ${HANDMAP_RATE:-500}
      HANDMAP_HAND_RATES: ${HANDMAP_HAND_RATES:-}
      HANDMAP_ROS2_COMMAND_TYPES: ${HANDMAP_ROS2_COMMAND_TYPES:-}
      HANDMAP_ROS2_TOPICS: ${HANDMAP_ROS2_TOPICS:-}
      HANDMAP_ROS2_PH_TOPIC: ${HANDMAP_ROS2_PH_TOPIC:-}
      HANDMAP_ROS2_TF: ${HANDMAP_ROS2_TF:-on}
      HANDMAP_ROS2_WAIT_SUBSCRIBERS: ${HANDMAP_ROS2_WAIT_SUBSCRIBERS:-0}
      HANDMAP_ROS2_ROBOT_STATES: ${HANDMAP_ROS2_ROBOT_STATES:-}
      HANDMAP_ROS2_ROBOT_STALE_S: ${HANDMAP_ROS2_ROBOT_STALE_S:-0.25}
      HANDMAP_ROS2_INPUT_TOPIC: ${HANDMAP_ROS2_INPUT_TOPIC:-}
      HANDMAP_SIDES: ${HANDMAP_SIDES:-right}
      ROS_DOMAIN_ID: ${ROS_DOMAIN_ID:-0}
      ROS_AUTOMATIC_DISCOVERY_RANGE: ${ROS_AUTOMATIC_DISCOVERY_RANGE:-SUBNET}
    depends_on: [router]
    restart: always
    # A second ros2 process kept idle with its ROS publishers matched, which takes over when the live one dies:
    # a cold start spends seconds on DDS discovery before its commands reach a subscriber (HANDMAP_STANDBY=0: none).
    x-handmap-standby: ${HANDMAP_STANDBY:-1}
    profiles: ["ros2"]

  mapper-allegro:
    <<: *mapper
    command: ["mapper", "--hand", "allegro"]
    labels: { org.handmap.hand: allegro }

  sim-allegro:
    <<: *sim
    command: ["sim", "--hand", "allegro"]
    labels: { org.handmap.hand: allegro }

  mapper-dlr_hit2:
    <<: *mapper
    command: ["mapper", "--hand", "dlr_hit2"]
    labels: { org.handmap.hand: dlr_hit2 }
    profiles: ["dlr_hit2", "all-hands"]

  sim-dlr_hit2:
    <<: *sim
    command: ["sim", "--hand", "dlr_hit2"]
    labels: { org.handmap.hand: dlr_hit2 }
    profiles: ["dlr_hit2", "all-hands"]

  mapper-ubhand4:
    <<: *mapper
    command: ["mapper", "--hand", "ubhand4"]
    labels: { org.handmap.hand: ubhand4 }
    profiles: ["ubhand4", "all-hands"]

  sim-ubhand4:
    <<: *sim
    command: ["sim", "--hand", "ubhand4"]
    labels: { org.handmap.hand: ubhand4 }
    profiles: ["ubhand4", "all-hands"]

  mapper-three_finger:
    <<: *mapper
    command: ["mapper", "--hand", "three_finger"]
    labels: { org.handmap.hand: three_finger }
    profiles: ["three_finger", "all-hands"]

  sim-three_finger:
    <<: *sim
    command: ["sim", "--hand", "three_finger"]
    labels: { org.handmap.hand: three_finger }
    profiles: ["three_finger", "all-hands"]

volumes:
  cache: {}
