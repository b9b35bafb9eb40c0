# The ground station: motion capture, the reference/operator side, recording and viewing.
#   TDACM_GROUND_ADDR=<this machine's address on the aircraft link> tdacm up deploy/ground.yaml
# The ground router listens on TDACM_GROUND_ADDR (loopback by default, for a one-machine trial
# beside deploy/aircraft.yaml); the aircraft's router connects to it, and so do the ground
# services. Secured by default, as deploy/aircraft.yaml is: mutual TLS with one certificate per
# service from TDACM_CERTS (default certs/; its router certificate must name TDACM_GROUND_ADDR:
# tdacm certs generate certs --san <ground address> ...), the default-deny access control of
# deploy/secure/ground-router.json5, and the operator's tools join with their own identity:
#   tdacm estop --tls certs --connect tls/<ground address>:7448
# TDACM_PLAINTEXT=1 is the explicit, logged opt-out (tcp/, no access control).
x-tdacm:
  connect: "tls/${TDACM_GROUND_ADDR:-127.0.0.1}:${TDACM_GROUND_PORT:-7448}"
  zenoh: {tls_dir: "${TDACM_CERTS:-certs}", identity: launcher,
          insecure_plaintext: "${TDACM_PLAINTEXT:-false}"}

x-service: &service
  image: tdacm:local
  build: {context: .., dockerfile: deploy/Dockerfile}
  network_mode: host
  environment: &bus
    TDACM_SET: >-
      zenoh.connect=['tls/${TDACM_GROUND_ADDR:-127.0.0.1}:${TDACM_GROUND_PORT:-7448}'];
      zenoh.tls_dir=${TDACM_CERTS:-certs};zenoh.insecure_plaintext=${TDACM_PLAINTEXT:-false};
      robot=${TDACM_ROBOT:-acm1}
    RERUN_ANALYTICS: "0"

services:
  ground-router:
    <<: *service
    command: >-
      tdacm run router --set instance=ground-router
      --set zenoh.config_file=deploy/secure/ground-router.json5
      --set "zenoh.listen=['tls/${TDACM_GROUND_ADDR:-127.0.0.1}:${TDACM_GROUND_PORT:-7448}']"

  groundlink:          # operator/heartbeat at 10 Hz: the aircraft holds when it stops coming
    <<: *service
    command: tdacm run groundlink
    depends_on: [ground-router]

  mocap:               # Vicon Tracker UDP object stream -> mocap/pose
    <<: *service
    command: tdacm run mocap --set port=${TDACM_VICON_PORT:-51001}
    depends_on: [ground-router]

  reference:           # the task: s_d and f_dn (operator commands: operator/cmd)
    <<: *service
    # the set-point inside the envelope: 0.75 x the experiment rod's chain limit (1.04 N)
    command: >-
      tdacm run reference --set scenario=${TDACM_SCENARIO:-hold} --set time_base=wall
      --set plant_dynamics=full --set model_preset=experiment
    depends_on: [ground-router]

  recorder:
    <<: *service
    command: tdacm run recorder --set "out=runs/flight_{utc}.mcap" --set deploy_config=deploy/ground.yaml
    depends_on: [ground-router]

  foxglove:            # Foxglove live view on loopback, ws://127.0.0.1:8765 (docs/foxglove.md); opt-in:
    <<: *service       # --profile foxglove. Its panels' operator/cmd and safety/estop go out under its
    profiles: [foxglove]   # own certificate (foxglove), which the ACL allows those two topics
    command: tdacm run foxglove --set port=${TDACM_FOXGLOVE_PORT:-8765}
    depends_on: [ground-router]

  viewer:              # serve a live Rerun view on loopback (rerun --connect the printed url)
    <<: *service
    command: tdacm run viewer --set mode=serve
    depends_on: [ground-router]
