# Hardware in the loop: the real device services, unchanged, against the sim serving the real
# protocols through the emulators (ATI RDT + netftapi2.xml, Vicon UDP, ODrive CAN Simple over
# socketcand, PX4 MAVLink, MJPEG over HTTP). Only the sim's inputs and outputs are re-routed:
#   vehicle/cmd -> vehicle -> MAVLink -> autopilot emulator -> hil/vehicle/cmd -> sim
#   arm/cmd -> tendons -> CAN -> motor emulator -> hil/arm/cmd -> sim
#   sim/force/wrench -> F/T emulator -> RDT -> force -> force/wrench
#   sim/truth -> Vicon emulator -> UDP -> mocap -> mocap/pose (and the autopilot's state)
#   camera/image -> MJPEG emulator -> HTTP -> vision -> vision/lines
#   tdacm up deploy/hil.yaml --for 20
#   tdacm experiment score runs/hil_*.mcap --status-clock wall     (the devices stamp wall time)
# The controller commands the bending strains only (a tendon-driven rod neither twists nor
# stretches under its tendons) and compensates the longer loop: the UAV path alone, controller ->
# MAVLink -> autopilot -> sim, is 20-30 ms (docs/control.md 11).
# The devices run at their own rates by default: F/T 1 kHz over RDT, the camera at 30 fps
# (640x480 MJPEG), Vicon at 100 Hz, the ODrives' CAN feedback at 100 Hz, and the controller
# commands on every step (a wrench or a frame). Sixteen processes then need more than a 2-core
# box has (docs/perf/README.md): there, run the 2-core rate profile, which keeps every
# protocol path but slows each stream (F/T 250 Hz, camera 15 fps, commands paced to 100 Hz,
# Vicon 20 Hz, CAN feedback 50 Hz; docs/control.md 11):
#   tdacm up deploy/hil.yaml --env-file deploy/hil-2core.env --for 20
# The actuators (vehicle, tendons, controller) hold without a safety/state younger than
# safety_deadline_s: 0.6 s here (6 supervisor periods), as the staleness thresholds below are
# relaxed for sixteen processes on two cores; the default and the aircraft keep 0.3 s.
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
      tdacm run sim --config deploy/config/sim.yaml --set dynamics=kinematic
      --set topics.arm_cmd=hil/arm/cmd --set topics.vehicle_cmd=hil/vehicle/cmd
      --set topics.force=sim/force/wrench --set rates.force=${TDACM_FT_RATE:-1000}
      --set rates.mocap=0 --set rates.vehicle_state=0 --set rates.arm_state=0
      --set rates.camera=${TDACM_CAMERA_FPS:-30}
      --set physics_hz=${TDACM_PHYSICS_HZ:-1000} --set steps_per_wake=1
      --set obey_safety=false --set rates.frames=0
    # the sim is the physical world here: the vehicle and tendon services obey safety/state and
    # their commands reach it through the autopilot and the motors (the sim alone would otherwise
    # ignore the spools during a hold and apply their travel in one step at OK).
    # sim time 0 close to Test 1's t = 0: the reference and controller are up first (the
    # device services need their emulators, which need the sim's data, so they start around it)
    depends_on: [router, reference, controller]

  # -- emulators serving the simulated state over the device protocols ---------------------
  ft_emulator:
    <<: *service
    command: >-
      tdacm run force.emulator --set source=bus --set rdt_port=${TDACM_RDT_PORT:-49152}
      --set rate_hz=${TDACM_FT_RATE:-1000} --set bus_input=wrench --set noise_counts=5000
      --set tcp_port=${TDACM_RDT_TCP_PORT:-49151} --set http_port=${TDACM_FT_HTTP_PORT:-8080}
    # a Nano17's own noise (5000 counts = 5 mN) on top of what it is fed: a real sensor is never
    # noiseless, and before the sim's first wrench (and whenever the sim stalls) the emulator
    # would otherwise repeat one reading exactly, which the supervisor takes for a stuck sensor
    depends_on: [router]
  vicon_emulator:
    <<: *service
    command: >-
      tdacm run mocap.emulator --set source=bus --set dest_port=${TDACM_VICON_PORT:-51001}
      --set rate_hz=${TDACM_VICON_RATE:-100}
    depends_on: [router]
    # mocap/pose is not in this loop (the autopilot reports the UAV state), but a stream the
    # supervisor sees lost trips it: below the loop, not starved (at nice 10 a CI run lost it 2 s)
    x-tdacm: {nice: 5}
  motor_emulator:
    <<: *service
    # the motors feel the sim's tendons: its stiffness and damping (tdacm/actuators.py), the
    # stretch computed here at 250 Hz (services/tendons/motors.py set_external_load); the
    # spools go to the sim at 100 Hz
    command: >-
      tdacm run tendons.emulator --set source=bus --set port=${TDACM_CAN_PORT:-29536}
      --set motors.axis.tendon_stiffness=2000 --set motors.axis.tendon_damping=2.0
      --set motors.sim_rate_hz=250 --set hil_rate_hz=100
      --set motors.encoder_rate_hz=${TDACM_CAN_FEEDBACK_HZ:-100}
      --set motors.torques_rate_hz=${TDACM_CAN_TORQUES_HZ:-100}
    depends_on: [router]
  autopilot_emulator:
    <<: *service
    command: >-
      tdacm run vehicle.emulator --set source=bus --set flavor=px4
      --set port=${TDACM_MAVLINK_PORT:-14540} --set initial_altitude_m=1.0 --set hil_rate_hz=200
      --set rc_offboard_switch=true
    depends_on: [router]
  camera_emulator:
    <<: *service
    command: >-
      tdacm run vision.camera_emulator --set source=bus --set port=${TDACM_MJPEG_PORT:-8081}
      --set fps=${TDACM_CAMERA_FPS:-30}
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
    x-tdacm: {nice: 5}
  frames:              # tf/frames from mocap + arm/state through the model, as on the aircraft
    <<: *service       # (the sim's own tree is off above: rates.frames=0)
    command: tdacm run frames --set model_preset=seed_probe
    depends_on: [router]
    x-tdacm: {nice: 10}   # for viewers only: below the loop
  tendons:
    <<: *service
    command: >-
      tdacm run tendons --set socketcand_port=${TDACM_CAN_PORT:-29536}
      --set endpoints_json=services/tendons/emulator_endpoints.json
      --set model_preset=seed_probe --set rate_hz=100 --set state_rate_hz=50
      --set "feedback_rates_hz={heartbeat: 5, encoder: ${TDACM_CAN_FEEDBACK_HZ:-100}, iq: 10, torques: ${TDACM_CAN_TORQUES_HZ:-100}}"
      --set safety_deadline_s=${TDACM_SAFETY_DEADLINE:-0.6}
    depends_on: [router]
  vehicle:
    <<: *service
    command: >-
      tdacm run vehicle --set url=udpout:127.0.0.1:${TDACM_MAVLINK_PORT:-14540}
      --set setpoint_rate_hz=100
      --set safety_deadline_s=${TDACM_SAFETY_DEADLINE:-0.6}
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
    command: tdacm run reference --set scenario=${TDACM_SCENARIO:-square} --set rate_hz=50
    depends_on: [router]
  controller:
    <<: *service
    # on tendons the arm bends only: J_t keeps the bending columns, and so loses the camera's
    # roll about the arm axis (a singular value that is 0 on the straight arm): the pseudo-
    # inverses are damped below 0.2 instead of amplifying it (docs/control.md 11); J_t is now
    # the virtual camera's, which has no roll row (smallest singular value 0.77): a guard
    command: >-
      tdacm run controller --config deploy/config/controller.yaml
      --set "arm_strains=[bend_y, bend_z]" --set pinv_sigma_min=0.2 --set pinv_mu_max=0.2
      --set delay_compensation_s=${TDACM_DELAY_COMP:-0.02}
      --set command_rate_hz=${TDACM_CMD_RATE:-0} --set status_rate_hz=${TDACM_STATUS_RATE:-50}
      --set safety_deadline_s=${TDACM_SAFETY_DEADLINE:-0.6}
      --set vision_hold_s=${TDACM_VISION_HOLD:-0.4}
      --set closing_speed_max=${TDACM_CLOSING_SPEED:-0.002}
    # 15 fps images reach the controller 80 ms late (median) on 2 cores: hold the vision
    # feedback only past 0.4 s, a stall of several frames. The probe closes on the wall at
    # 2 mm/s at most (the aircraft's 5 mm/s): a push overshoots by about k_e * speed * delay,
    # and on a saturated 2-core host the command path's delay has tails past 100 ms
    # (docs/control.md 11)
    depends_on: [router]
    restart: on-failure
    x-tdacm:
      no_restart_in_contact: true
  recorder:
    <<: *service
    command: tdacm run recorder --set "out=${TDACM_REC_DIR:-runs}/hil_{utc}.mcap" --set deploy_config=deploy/hil.yaml
    depends_on: [router]
    x-tdacm: {nice: 5}   # below the loop, as in deploy/sim.yaml
  safety:
    <<: *service
    command: >-
      tdacm run safety --config deploy/config/safety.yaml
      --set "required_services=[force, mocap, tendons, vehicle, vision, controller]"
      --set arm_settle_s=${TDACM_ARM_SETTLE:-1} --set check_period_s=0.01
      --set lines_timeout_s=${TDACM_LINES_TIMEOUT:-1.5}
      --set wrench_timeout_s=${TDACM_WRENCH_TIMEOUT:-0.3}
      --set stuck_wrench_exact_samples=${TDACM_STUCK_WRENCH_SAMPLES:-400}
      --set stuck_wrench_window=${TDACM_STUCK_WRENCH_WINDOW:-800}
      --set stuck_lines_exact_frames=${TDACM_STUCK_LINES_FRAMES:-60}
    # The emulators serve the sim's newest wrench (1 kHz) and frame (30 fps) at the sim's own
    # rates: a stalled sim makes them repeat exactly, so the stuck-at checks wait 400 readings
    # (0.4 s, past the wrench timeout's 0.3 s) with noise-floor blocks of 800, and 60 frames
    # (2 s, past the lines timeout's 1.5 s); the 2-core profile scales them to its rates.
    # twice the processes of deploy/sim.yaml on the same cores: stalls of one stream run longer
    # (a CI run of 2026-12-15 tripped on a wrench 208-224 ms old and lines 1.15 s old) and the
    # stack's first second is its busiest (the device services finish starting as the loop
    # begins): OK only once everything has been steady for 1 s. The aircraft keeps 20 ms / 200 ms.
    depends_on: [router]
    # fail closed: every actuator holds without a fresh safety/state; a restarted supervisor
    # starts latched (supervisor_restarted) until `tdacm operator reset` (docs/safety.md)
    restart: always
    x-tdacm: {backoff_s: 0.5}
