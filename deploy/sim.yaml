# The simulated closed loop, distributed over Zenoh: one OS process per service, on loopback.
#   tdacm up deploy/sim.yaml --for 60        (plain processes, supervised by tdacm up)
#   docker-compose -f deploy/sim.yaml up     (one container per service, host network)
# Every service is a client of the router; TDACM_PORT moves the whole stack to another port.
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

  sim:                 # drop-in for the aircraft: model, motors, camera, F/T, mocap
    <<: *service
    command: tdacm run sim --config deploy/config/sim.yaml --set dynamics=${TDACM_SIM_DYNAMICS:-full}
    depends_on: [router, reference, vision, controller]   # sim time 0 = Test 1's t = 0

  reference:           # s_d and f_dn of Test 1 (TDACM_SCENARIO=infinity: Test 2), on the sim's time
    <<: *service
    # on the full dynamics the force levels sit inside the capability envelope: 0.75 x the
    # chain limit (0.81 N for seed_probe), then 0.5 N; the paper's 2.5 N on the kinematic plant
    command: tdacm run reference --set scenario=${TDACM_SCENARIO:-square} --set plant_dynamics=${TDACM_SIM_DYNAMICS:-full}
    depends_on: [router]

  vision:              # camera/image -> vision/lines, matched to the reference lines
    <<: *service
    command: tdacm run vision --config deploy/config/vision.yaml
    depends_on: [router]

  controller:          # CFTSMC + RBFNN: lines + wrench -> vehicle/cmd + arm/cmd
    <<: *service
    # the full dynamics get the compliant-plant law option (docs/full_dynamics.md)
    command: tdacm run controller --config deploy/config/controller.yaml --set plant_dynamics=${TDACM_SIM_DYNAMICS:-full}
    depends_on: [router]
    restart: on-failure
    x-tdacm:
      no_restart_in_contact: true

  recorder:            # every topic to MCAP
    <<: *service
    command: tdacm run recorder --set "out=${TDACM_REC_DIR:-runs}/sim_{utc}.mcap" --set deploy_config=deploy/sim.yaml
    depends_on: [router]
    x-tdacm: {nice: 5}   # below the loop, enough to keep up (a starved reader would stall the bus)

  foxglove:            # Foxglove live view, ws://127.0.0.1:8765 (docs/foxglove.md); opt-in:
    <<: *service       # tdacm up deploy/sim.yaml --profile foxglove
    profiles: [foxglove]
    command: tdacm run foxglove --set port=${TDACM_FOXGLOVE_PORT:-8765}
    depends_on: [router]
    x-tdacm: {nice: 10}

  viewer:              # Rerun recording of the run (open with: rerun runs/sim.rrd); opt-in:
    <<: *service       # tdacm up deploy/sim.yaml --profile viewer (it costs a quarter of a core)
    profiles: [viewer]
    command: tdacm run viewer --set mode=save --set out=runs/sim.rrd --set scalar_hz=100
    depends_on: [router]
    x-tdacm: {nice: 10}

  ros2:                # ROS 2 interop: curated topics in rmw_zenoh's format on domain 0; opt-in:
    <<: *service       # tdacm up deploy/sim.yaml --profile ros2 (docs/ros2.md)
    profiles: [ros2]
    command: tdacm run ros2 --set domain_id=${ROS_DOMAIN_ID:-0}
    depends_on: [router]
    x-tdacm: {nice: 10}

  safety:              # supervisor: staleness, liveliness, NaN/range, force limit, geofence, e-stop
    <<: *service
    # the full dynamics (and the aircraft) get the buckling guard: f_dn past 0.9 x the chain
    # limit is refused, a push past it or a growing bend retreats (docs/safety.md)
    command: tdacm run safety --config deploy/config/safety.yaml --set plant_dynamics=${TDACM_SIM_DYNAMICS:-full}
    depends_on: [router]
    # fail closed: every actuator holds without a fresh safety/state; a restarted supervisor
    # starts latched (supervisor_restarted) until `tdacm operator reset` (docs/safety.md)
    restart: always
    x-tdacm: {backoff_s: 0.5}
