# The aircraft half of the split deploy, with the sim standing in for the four device services
# (force, tendons, vehicle, the camera): deploy/aircraft.yaml's router, security settings,
# supervisor (OK only on the operator's reset) and onboard recorder, the sim stack's loop and
# relaxed thresholds.
#   TDACM_CERTS=certs TDACM_PORT=7447 TDACM_LINK_PORT=7448 TDACM_REC_DIR=runs \
#     tdacm up tests/security/stacks/split-aircraft.yaml     (beside split-ground.yaml)
x-tdacm:
  connect: "tls/127.0.0.1:${TDACM_PORT:-7447}"
  zenoh: {tls_dir: "${TDACM_CERTS:-certs}", identity: launcher,
          insecure_plaintext: "${TDACM_PLAINTEXT:-false}"}

x-service: &service
  environment: &bus
    TDACM_SET: >-
      zenoh.connect=['tls/127.0.0.1:${TDACM_PORT:-7447}'];zenoh.tls_dir=${TDACM_CERTS:-certs};
      zenoh.insecure_plaintext=${TDACM_PLAINTEXT:-false};robot=${TDACM_ROBOT:-acm1}
    RERUN_ANALYTICS: "0"

services:
  aircraft-router:
    <<: *service
    command: >-
      tdacm run router --set instance=aircraft-router
      --set zenoh.config_file=deploy/secure/aircraft-router.json5
      --set "zenoh.listen=['tls/127.0.0.1:${TDACM_PORT:-7447}']"
      --set "zenoh.connect=['tls/127.0.0.1:${TDACM_LINK_PORT:-7448}']"
  vision:
    <<: *service
    command: tdacm run vision --config deploy/config/vision.yaml
    depends_on: [aircraft-router]
  controller:
    <<: *service
    command: tdacm run controller --config deploy/config/controller.yaml
    depends_on: [aircraft-router]
  safety:
    <<: *service
    command: >-
      tdacm run safety --config deploy/config/safety.yaml --set auto_arm=false
      --set operator_timeout_s=0.5 --set partition_grace_s=${TDACM_PARTITION_GRACE_S:-2}
    depends_on: [aircraft-router]
  recorder_aircraft:   # deploy/aircraft.yaml's onboard flight recorder, its own identity: what
    # a fault loses on board (benchmarks/secure_faults.py reads its transport gaps)
    <<: *service
    command: >-
      tdacm run recorder --set "out=${TDACM_REC_DIR:-runs}/aircraft_{utc}.mcap"
      --set instance=recorder_aircraft --set fsync=true
    depends_on: [aircraft-router]
  sim:
    <<: *service
    command: tdacm run sim --config deploy/config/sim.yaml --set dynamics=kinematic
    depends_on: [aircraft-router, vision, controller, safety]
