# Fault-injection stack for the F/T device link: the sim serves sim/truth, the ATI emulator
# serves it over RDT, the real force service reads it; the supervisor watches force/wrench and
# vehicle/state (no camera in this stack). The emulator's HTTP test hooks inject loss and freezes.
# The force service stamps with wall time, the sim's vehicle state with sim time (which falls
# behind when the sim slips): two clock domains for the supervisor.
#   TDACM_PORT=7461 tdacm up tests/safety/stacks/hil-force-safety.yaml --for 60
x-tdacm:
  connect: "tcp/127.0.0.1:${TDACM_PORT:-7447}"

x-service: &service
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
      tdacm run sim --config deploy/config/sim.yaml --set dynamics=kinematic --set rates.force=0 --set rates.camera=0
    depends_on: [router]
  force_emulator:
    <<: *service
    command: >-
      tdacm run force.emulator --set source=bus --set rdt_port=${TDACM_RDT_PORT:-49152}
      --set tcp_port=${TDACM_RDT_TCP_PORT:-49151} --set http_port=${TDACM_FT_HTTP_PORT:-8080}
      --set health_period_s=0.2 --set noise_counts=5000
    # a Nano17's noise (5000 counts = 5 mN): sim/truth is noiseless and comes at a tenth of
    # the RDT rate, so without it the device would repeat readings exactly, a stuck sensor
    depends_on: [router]
  force:
    <<: *service
    command: >-
      tdacm run force --set rdt_port=${TDACM_RDT_PORT:-49152}
      --set tcp_port=${TDACM_RDT_TCP_PORT:-49151} --set http_port=${TDACM_FT_HTTP_PORT:-8080}
      --set health_period_s=0.2
    depends_on: [force_emulator]
  safety:
    <<: *service
    command: >-
      tdacm run safety --set "watch=[force/wrench, vehicle/state]"
      --set wrench_timeout_s=${TDACM_WRENCH_TIMEOUT:-0.02}
      --set vehicle_timeout_s=${TDACM_VEHICLE_TIMEOUT:-0.1}
      --set silence_factor=${TDACM_SILENCE_FACTOR:-3}
      --set "required_services=[sim, force]"
      --set "clock_domains={vehicle/state: sim}"
    depends_on: [router]
