# mimic's two-host deployment: a control host and a training host, one zenoh router each,
# the routers connected; every service connects (client mode) to its own host's router.
#
#   docker compose up                       both hosts on one Docker engine (two networks)
#   COMPOSE_PROFILES=training docker compose up                                          on the training PC
#   COMPOSE_PROFILES=control MIMIC_PEER_ROUTER=tcp/<training-pc>:7448 docker compose up   on the control PC
#
# The control host's router connects to the training host's (MIMIC_PEER_ROUTER, default the
# training router on the backbone network); the training router only listens. On its PC the
# training router is published on host port MIMIC_TRAINING_PORT (default 7448, so that on one
# engine the two routers do not both claim 7447); the control router on 7447.
#
# Probe from any machine that reaches a router:
#   zenoh --mode client --connect tcp/<control-pc>:7447 liveliness get -k 'mimic/service/**'
#
# Real-time scheduling: the routers, motion-mapping, balance-control, the simulations and
# trajectory-planning ask for SCHED_FIFO (their realtime_priority setting, shared/realtime.py), which
# needs CAP_SYS_NICE: every container here is granted it. On a kernel with RT group scheduling
# (CONFIG_RT_GROUP_SCHED, cgroup v1) a container also needs RT time: add cpu_rt_runtime: 950ms.
# Without either the service logs one warning and runs under the normal scheduler (health detail
# "scheduling" says which it got).

x-control: &control
  image: mimic-control:0.1.0
  build: {context: ., dockerfile: docker/control.Dockerfile}
  profiles: [control]
  networks: [control]
  restart: unless-stopped
  cap_add: [SYS_NICE]
  depends_on: {router-control: {condition: service_healthy}}  # a service started first exits: no router
  environment: &control-env
    MIMIC_ROUTER: tcp/router-control:7447
    MIMIC_ROOT: ${MIMIC_ROOT:-mimic}

x-training: &training
  image: mimic-training:0.1.0
  build: {context: ., dockerfile: docker/training.Dockerfile}
  profiles: [training]
  networks: [training]
  restart: unless-stopped
  cap_add: [SYS_NICE]
  depends_on: {router-training: {condition: service_healthy}}
  environment: &training-env
    MIMIC_ROUTER: tcp/router-training:7447
    MIMIC_ROOT: ${MIMIC_ROOT:-mimic}

x-health: &health
  interval: 10s
  timeout: 5s
  retries: 3
  start_period: 20s

x-router-health: &router-health
  test: ["CMD", "python", "-m", "shared.healthcheck", "--router"]
  interval: 5s
  timeout: 5s
  retries: 3
  start_period: 10s

services:
  router-control:
    image: mimic-control:0.1.0
    build: {context: ., dockerfile: docker/control.Dockerfile}
    profiles: [control]
    command: ["python", "-m", "shared.router", "--listen", "tcp/0.0.0.0:7447", "--connect", "${MIMIC_PEER_ROUTER:-tcp/router-training:7447}"]
    networks: [control, backbone]
    ports: ["7447:7447"]
    restart: unless-stopped
    cap_add: [SYS_NICE]
    healthcheck: *router-health

  router-training:
    image: mimic-training:0.1.0
    build: {context: ., dockerfile: docker/training.Dockerfile}
    profiles: [training]
    command: ["python", "-m", "shared.router", "--listen", "tcp/0.0.0.0:7447"]
    networks: [training, backbone]
    ports: ["${MIMIC_TRAINING_PORT:-7448}:7447"]
    restart: unless-stopped
    cap_add: [SYS_NICE]
    healthcheck: *router-health

  capture-replay:
    <<: *control
    command: ["python", "-m", "services.capture_replay"]
    volumes: ["${MIMIC_RECORDINGS:-./recordings}:/recordings:ro"]
    environment: {<<: *control-env, MIMIC_RECORDINGS_DIR: /recordings}  # `mimic replay walk.bvh` reads /recordings/walk.bvh
    healthcheck: {<<: *health, test: ["CMD", "python", "-m", "shared.healthcheck", "capture-replay"]}

  motion-mapping:
    <<: *control
    command: ["python", "-m", "services.motion_mapping"]
    environment:
      <<: *control-env
      MIMIC_METHOD: ${MIMIC_METHOD:-ga_lvvj}
      MIMIC_UPPER_FRAME_BLEND: ${MIMIC_UPPER_FRAME_BLEND:-1.0}
      MIMIC_HEADING_WINDOW_S: ${MIMIC_HEADING_WINDOW_S:-0.0}
    healthcheck: {<<: *health, test: ["CMD", "python", "-m", "shared.healthcheck", "motion-mapping"]}

  evaluation:
    <<: *control
    command: ["python", "-m", "services.evaluation"]
    healthcheck: {<<: *health, test: ["CMD", "python", "-m", "shared.healthcheck", "evaluation"]}

  simulation-nao:
    <<: *control
    command: ["python", "-m", "services.simulation", "--robot", "nao"]
    volumes: ["${MIMIC_RUNS:-./runs}:/runs"]  # render to /runs/<name>.mp4; the folder must be writable by uid 65534 (nobody)
    healthcheck: {<<: *health, test: ["CMD", "python", "-m", "shared.healthcheck", "simulation-nao"]}

  simulation-jaco2:
    <<: *control
    command: ["python", "-m", "services.simulation", "--robot", "jaco2"]
    volumes: ["${MIMIC_RUNS:-./runs}:/runs"]
    healthcheck: {<<: *health, test: ["CMD", "python", "-m", "shared.healthcheck", "simulation-jaco2"]}

  balance-control:
    <<: *control
    command: ["python", "-m", "services.balance_control"]
    environment:
      <<: *control-env
      MIMIC_BYPASS: ${MIMIC_BYPASS:-false}
    healthcheck: {<<: *health, test: ["CMD", "python", "-m", "shared.healthcheck", "balance-control"]}

  trajectory-planning:
    <<: *control
    command: ["python", "-m", "services.trajectory_planning"]
    healthcheck: {<<: *health, test: ["CMD", "python", "-m", "shared.healthcheck", "trajectory-planning"]}

  policy-inference:
    <<: *training
    command: ["python", "-m", "services.policy_inference"]
    # the policies from the host (a newly trained one without a rebuild: MIMIC_POLICY=/opt/mimic/models/policies/<name>)
    volumes: ["${MIMIC_POLICIES:-./models/policies}:/opt/mimic/models/policies:ro"]
    environment:
      <<: *training-env
      MIMIC_POLICY: ${MIMIC_POLICY:-/opt/mimic/models/policies/jaco2_reach}
      MIMIC_PLANNER: ${MIMIC_PLANNER:-policy}
    healthcheck: {<<: *health, test: ["CMD", "python", "-m", "shared.healthcheck", "policy-inference"]}

networks:
  control: {}
  training: {}
  backbone: {}
