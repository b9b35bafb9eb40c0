# The ground station: motion capture, the reference/operator side, recording and viewing.
#   TDACM_GROUND_ADDR=<this machine's address on the aircraft link> tdacm up deploy/ground.yaml
# The ground router listens on TDACM_GROUND_ADDR (loopback by default, for a one-machine trial
# beside deploy/aircraft.yaml); the aircraft's router connects to it.
x-tdacm:
  connect: "tcp/127.0.0.1:${TDACM_GROUND_PORT:-7448}"

x-service: &service
  image: tdacm:local
  build: {context: .., dockerfile: deploy/Dockerfile}
  network_mode: host
  environment: &bus
    TDACM_SET: "zenoh.connect=['tcp/127.0.0.1:${TDACM_GROUND_PORT:-7448}'];robot=${TDACM_ROBOT:-acm1}"
    RERUN_ANALYTICS: "0"

services:
  router:
    <<: *service
    command: >-
      tdacm run router
      --set "zenoh.listen=['tcp/${TDACM_GROUND_ADDR:-127.0.0.1}:${TDACM_GROUND_PORT:-7448}']"

  mocap:               # Vicon Tracker UDP object stream -> mocap/pose
    <<: *service
    command: tdacm run mocap --set port=${TDACM_VICON_PORT:-51001}
    depends_on: [router]

  reference:           # the task: s_d and f_dn (operator commands: operator/cmd)
    <<: *service
    command: tdacm run reference --set scenario=${TDACM_SCENARIO:-hold} --set time_base=wall
    depends_on: [router]

  recorder:
    <<: *service
    command: tdacm run recorder --set "out=runs/flight_{utc}.mcap" --set deploy_config=deploy/ground.yaml
    depends_on: [router]

  viewer:              # serve a live Rerun view on loopback (rerun --connect the printed url)
    <<: *service
    command: tdacm run viewer --set mode=serve
    depends_on: [router]
