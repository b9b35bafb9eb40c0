# A small stack for the launcher tests: router, a relay and a publisher, as plain processes.
x-tdacm:
  connect: "tcp/127.0.0.1:${TDACM_PORT:-7447}"
x-bus: &bus
  TDACM_SET: "zenoh.connect=['tcp/127.0.0.1:${TDACM_PORT:-7447}'];health_period_s=0.5"

services:
  router:
    command: tdacm run router --set zenoh.listen=['tcp/127.0.0.1:${TDACM_PORT:-7447}']
  relay:
    command: python tests/runtime/relay_service.py
    environment: *bus
    depends_on: [router]
    restart: "${RELAY_RESTART:-no}"
    x-tdacm:
      backoff_s: 0.1
      no_restart_in_contact: true
  ticker:              # started nice, as a recorder or viewer would be
    command: python tests/runtime/ticker.py
    environment: *bus
    depends_on: [router]
    x-tdacm: {nice: 7}
