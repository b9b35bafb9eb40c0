# Hardware in the loop: the real device services, unchanged, against the sim serving the real
# protocols through the emulators (ATI RDT + netftapi2.xml, Vicon UDP, ODrive CAN Simple over
# socketcand, PX4 MAVLink, MJPEG over HTTP). Only the sim's inputs and outputs are re-routed:
#   vehicle/cmd -> vehicle -> MAVLink -> autopilot emulator -> hil/vehicle/cmd -> sim
#   arm/cmd -> tendons -> CAN -> motor emulator -> hil/arm/cmd -> sim
#   sim/truth -> F/T emulator -> RDT -> force -> force/wrench;  Vicon likewise -> mocap/pose
#   camera/image -> MJPEG emulator -> HTTP -> vision -> vision/lines
#   tdacm up deploy/hil.yaml --for 30
x-tdacm:
  connect: "tcp/127.0.0.1:${TDACM_PORT:-7447}"

x-service: &service
  image: tdacm:local
  build: {context: .., dockerfile: deploy/Dockerfile}
  network_mode: host
  environment: &bus
    TDACM_SET: "zenoh.connect=['tcp/127.0.0.1:${TDACM_PORT:-7447}'];robot=${TDACM_ROBOT:-acm1}"
    RERUN_ANALYTICS: "0"

services:
  router:
    <<: *service
    command: tdacm run router --set "zenoh.listen=['tcp/127.0.0.1:${TDACM_PORT:-7447}']"

  sim:
    <<: *service
    command: >-
      tdacm run sim --config deploy/config/sim.yaml
      --set topics.arm_cmd=hil/arm/cmd --set topics.vehicle_cmd=hil/vehicle/cmd
      --set rates.force=0 --set rates.mocap=0 --set rates.vehicle_state=0 --set rates.arm_state=0
    # sim time 0 close to Test 1's t = 0: the reference and controller are up first (the
    # device services need their emulators, which need the sim's data, so they start around it)
    depends_on: [router, reference, controller]

  # -- emulators serving the simulated state over the device protocols ---------------------
  ft_emulator:
    <<: *service
    command: >-
      tdacm run force.emulator --set source=bus --set rdt_port=${TDACM_RDT_PORT:-49152}
      --set tcp_port=${TDACM_RDT_TCP_PORT:-49151} --set http_port=${TDACM_FT_HTTP_PORT:-8080}
    depends_on: [router]
  vicon_emulator:
    <<: *service
    command: >-
      tdacm run mocap.emulator --set source=bus --set dest_port=${TDACM_VICON_PORT:-51001}
    depends_on: [router]
  motor_emulator:
    <<: *service
    command: tdacm run tendons.emulator --set source=bus --set port=${TDACM_CAN_PORT:-29536}
    depends_on: [router]
  autopilot_emulator:
    <<: *service
    command: >-
      tdacm run vehicle.emulator --set source=bus --set flavor=px4
      --set port=${TDACM_MAVLINK_PORT:-14540} --set initial_altitude_m=1.0
      --set rc_offboard_switch=true
    depends_on: [router]
  camera_emulator:
    <<: *service
    command: tdacm run camera_emulator --set source=bus --set port=${TDACM_MJPEG_PORT:-8081}
    depends_on: [router]

  # -- the hardware services, exactly as on the aircraft -------------------------------------
  force:
    <<: *service
    command: >-
      tdacm run force --set rdt_port=${TDACM_RDT_PORT:-49152}
      --set tcp_port=${TDACM_RDT_TCP_PORT:-49151} --set http_port=${TDACM_FT_HTTP_PORT:-8080}
    depends_on: [router]
  mocap:
    <<: *service
    command: tdacm run mocap --set port=${TDACM_VICON_PORT:-51001}
    depends_on: [router]
  tendons:
    <<: *service
    command: tdacm run tendons --set socketcand_port=${TDACM_CAN_PORT:-29536}
    depends_on: [router]
  vehicle:
    <<: *service
    command: tdacm run vehicle --set url=udpout:127.0.0.1:${TDACM_MAVLINK_PORT:-14540}
    depends_on: [router]
  vision:
    <<: *service
    command: >-
      tdacm run vision --config deploy/config/vision.yaml --set source=http
      --set url=http://127.0.0.1:${TDACM_MJPEG_PORT:-8081}/stream.mjpg
    depends_on: [router]

  # -- the same control side as deploy/sim.yaml ----------------------------------------------
  reference:
    <<: *service
    command: tdacm run reference --set scenario=${TDACM_SCENARIO:-square}
    depends_on: [router]
  controller:
    <<: *service
    command: tdacm run controller --config deploy/config/controller.yaml
    depends_on: [router]
    restart: on-failure
    x-tdacm:
      no_restart_in_contact: true
  recorder:
    <<: *service
    command: tdacm run recorder --set "out=${TDACM_REC_DIR:-runs}/hil_{utc}.mcap" --set deploy_config=deploy/hil.yaml
    depends_on: [router]
  safety:
    <<: *service
    command: >-
      tdacm run safety --config deploy/config/safety.yaml
      --set "required_services=[force, mocap, tendons, vehicle, vision, controller]"
    depends_on: [router]
