# Onboard the aircraft (companion computer): the hardware services and the controller.
# It meets deploy/ground.yaml through one explicit router-to-router link (no scouting), secured
# by default: every service joins over mutual TLS with its own certificate (its name is its
# identity), and both routers enforce the default-deny access control of deploy/secure/ (only
# the supervisor may publish safety/state; docs/safety.md, "Threat model"):
#   tdacm certs generate certs --san <ground address> --san <aircraft address>   (once; copy it)
#   TDACM_GROUND_ADDR=<ground address> tdacm up deploy/aircraft.yaml
# TDACM_CERTS names the certificate directory (default certs/, beside deploy/).
# Plaintext is an explicit opt-out that every process logs as a warning: TDACM_PLAINTEXT=1
# (tls/ endpoints become tcp/, access control off; a bench without certificates only).
# Device addresses are settings; set them for your aircraft (docs/hardware.md):
#   TDACM_FT_HOST (ATI Net F/T), TDACM_CAN_IF (socketcan channel), TDACM_MAVLINK_URL, TDACM_CAMERA,
#   TDACM_ODRIVE_FLAT_JSON (the ODrives' firmware flat_endpoints.json: the tendons service sets
#   their watchdog with it and does not start without it; docs/hardware_tendons_vehicle.md)
x-tdacm:
  connect: "tls/127.0.0.1:${TDACM_PORT:-7447}"
  zenoh: {tls_dir: "${TDACM_CERTS:-certs}", identity: launcher,
          insecure_plaintext: "${TDACM_PLAINTEXT:-false}"}

x-service: &service
  image: tdacm:local
  build: {context: .., dockerfile: deploy/Dockerfile}
  network_mode: host
  privileged: true     # CAN, serial and V4L2 devices
  environment: &bus
    TDACM_SET: >-
      zenoh.connect=['tls/127.0.0.1:${TDACM_PORT:-7447}'];zenoh.tls_dir=${TDACM_CERTS:-certs};
      zenoh.insecure_plaintext=${TDACM_PLAINTEXT:-false};robot=${TDACM_ROBOT:-acm1}

services:
  aircraft-router:     # onboard router: local services on loopback, one link to the ground
    <<: *service
    command: >-
      tdacm run router --set instance=aircraft-router
      --set zenoh.config_file=deploy/secure/aircraft-router.json5
      --set "zenoh.listen=['tls/127.0.0.1:${TDACM_PORT:-7447}']"
      --set "zenoh.connect=['tls/${TDACM_GROUND_ADDR:-127.0.0.1}:${TDACM_GROUND_PORT:-7448}']"

  force:               # ATI Net F/T (Nano17) over RDT/UDP; calibration read from the sensor
    <<: *service
    command: tdacm run force --set host=${TDACM_FT_HOST:-127.0.0.1} --set http_port=80
    depends_on: [aircraft-router]

  tendons:             # four ODrive tendon motors on SocketCAN
    <<: *service
    command: >-
      tdacm run tendons --set can_interface=socketcan --set can_channel=${TDACM_CAN_IF:-can0}
      --set model_preset=experiment
      --set endpoints_json=${TDACM_ODRIVE_FLAT_JSON:-/etc/tdacm/flat_endpoints.json}
    depends_on: [aircraft-router]

  vehicle:             # PX4 offboard (or ArduPilot guided) over MAVLink
    <<: *service
    command: >-
      tdacm run vehicle --set url=${TDACM_MAVLINK_URL:-udpout:127.0.0.1:14540}
      --set flavor=${TDACM_AUTOPILOT:-px4}
    depends_on: [aircraft-router]

  vision:              # the tip camera (V4L2, MJPG 640x480 at 30 fps) -> vision/lines
    <<: *service
    command: >-
      tdacm run vision --set source=v4l2 --set device=${TDACM_CAMERA:-/dev/video0}
      --set reference=topic --set publish_image=true
    depends_on: [aircraft-router]

  safety:              # supervisor with the default thresholds and the buckling guard (the
    # envelope's chain limit of the experiment rod); OK only on the operator's reset
    # and while the ground's heartbeat comes (deploy/ground.yaml groundlink): on a partition it
    # holds, then retreats after the grace period
    <<: *service
    command: >-
      tdacm run safety --set auto_arm=false --set model_preset=experiment --set plant_dynamics=full
      --set model_basis=constant
      --set "required_services=[force, tendons, vehicle, vision, controller]"
      --set operator_timeout_s=${TDACM_OPERATOR_TIMEOUT_S:-0.5}
      --set partition_grace_s=${TDACM_PARTITION_GRACE_S:-5}
    depends_on: [aircraft-router]
    # fail closed: every actuator holds without a fresh safety/state; a restarted supervisor
    # starts latched (supervisor_restarted) until `tdacm operator reset` (docs/safety.md)
    restart: always
    x-tdacm: {backoff_s: 0.5}

  frames:              # tf/frames: mocap/pose (from the ground) + arm/state through the tendon
    # service's model (services/frames), for Foxglove, ROS 2 and Rerun; below the loop
    <<: *service
    command: tdacm run frames --set model_preset=experiment
    depends_on: [aircraft-router]
    x-tdacm: {nice: 10}

  recorder_aircraft:   # onboard flight recorder: kept across a lost ground link and a power
    # loss (fsync of every closed chunk: at most the chunk in progress, flush_period_s 1 s, is
    # lost; docs/record_replay.md). Its own instance name: the ground station has a recorder too
    <<: *service
    command: >-
      tdacm run recorder --set "out=${TDACM_REC_DIR:-runs}/aircraft_{utc}.mcap"
      --set instance=recorder_aircraft --set fsync=true --set deploy_config=deploy/aircraft.yaml
    depends_on: [aircraft-router]
    restart: on-failure

  controller:          # the compliant-plant law option (docs/full_dynamics.md): the aircraft is the
    # full dynamics; its model is the tendon service's (one constant section: arm/state's q)
    <<: *service
    command: >-
      tdacm run controller --config deploy/config/controller.yaml --set model_preset=experiment
      --set plant_dynamics=full --set model_basis=constant
      --set auto_start=false --set lines_timeout_s=0.2 --set wrench_timeout_s=0.02
      --set state_timeout_s=0.1 --set vision_hold_s=0.15
    depends_on: [aircraft-router]
    restart: on-failure
    x-tdacm:
      no_restart_in_contact: true
