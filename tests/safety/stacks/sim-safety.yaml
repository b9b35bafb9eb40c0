# Fault-injection stack (tests/safety, benchmarks/faults.py): deploy/sim.yaml's closed loop plus
# the safety supervisor, without the viewer. Thresholds come from the environment so that the CI
# test can relax them for a loaded box while the benchmark runs the defaults of issue 8.
#   TDACM_PORT=7460 tdacm up tests/safety/stacks/sim-safety.yaml --for 60
x-tdacm:
  connect: "tcp/127.0.0.1:${TDACM_PORT:-7447}"

x-service: &service
  environment: &bus
    TDACM_SET: "zenoh.connect=['tcp/127.0.0.1:${TDACM_PORT:-7447}'];robot=${TDACM_ROBOT:-acm1}"
    RERUN_ANALYTICS: "0"

services:
  router:              # the aircraft router's part: restarted after a kill; every client
    # reconnects by itself and the actuators hold until the supervisor's fresh state + a reset
    <<: *service
    command: tdacm run router --set "zenoh.listen=['tcp/127.0.0.1:${TDACM_PORT:-7447}']"
    restart: always
    x-tdacm: {backoff_s: 0.5}
  sim:
    <<: *service
    command: tdacm run sim --config deploy/config/sim.yaml --set dynamics=kinematic --set rates.force=${TDACM_FT_HZ:-500}
    depends_on: [router]
  reference:
    <<: *service
    command: tdacm run reference --set scenario=${TDACM_SCENARIO:-square}
    depends_on: [router]
  vision:              # restarted after a kill, so that one stack measures every fault
    <<: *service
    command: tdacm run vision --config deploy/config/vision.yaml
    depends_on: [router]
    restart: on-failure
    x-tdacm: {backoff_s: 0.5}
  controller:
    <<: *service
    command: >-
      tdacm run controller --config deploy/config/controller.yaml
      --set command_rate_hz=${TDACM_CMD_RATE:-0} --set status_rate_hz=${TDACM_STATUS_RATE:-0}
      --set lines_timeout_s=${TDACM_CTRL_LINES_TIMEOUT:-1.0}
    depends_on: [router]
    restart: on-failure
    x-tdacm: {no_restart_in_contact: true, backoff_s: 0.5}
  recorder:            # "full disk": the fault sets RLIMIT_FSIZE on it (EFBIG, then it exits 1)
    <<: *service
    command: tdacm run recorder --set out=${TDACM_REC_OUT:-runs/faults.mcap}
    depends_on: [router]
    restart: on-failure
    x-tdacm: {backoff_s: 0.5}
  safety:
    <<: *service
    command: >-
      tdacm run safety --set wrench_timeout_s=${TDACM_WRENCH_TIMEOUT:-0.02}
      --set lines_timeout_s=${TDACM_LINES_TIMEOUT:-0.2}
      --set vehicle_timeout_s=${TDACM_VEHICLE_TIMEOUT:-0.1}
      --set silence_factor=${TDACM_SILENCE_FACTOR:-3}
      --set "required_services=${TDACM_REQUIRED:-[sim, vision, controller, recorder]}"
      --set takeover_commands=true
    depends_on: [router]
    restart: always      # supervisor SIGKILL: back, latched, until the operator resets
    x-tdacm: {backoff_s: 0.5}
