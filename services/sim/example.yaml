# tdacm run sim --config services/sim/example.yaml
# Every key is optional; `tdacm run sim --print-settings` shows them all with their defaults.
# The model itself (rod, UAV, wall, sensor noise) comes from a preset or a SimParams YAML file.
robot: acm1
zenoh:
  connect: ["tcp/127.0.0.1:7447"]   # loopback router; multicast scouting stays off
preset: seed                        # the paper's simulation rod; `experiment` = Nitinol rod
# params_file: my_params.yaml       # a full SimParams YAML instead of the preset
# basis: linear                     # named strain basis (constant, sections3, linear, ...)
physics_hz: 1000
pacing: realtime                    # or lockstep (follows Clock stamps on topics.clock_in)
real_time_factor: 1.0
rates:                              # Hz of sim time; 0 switches an output off (HIL)
  camera: 30
  force: 1000
  mocap: 100
  vehicle_state: 100
  arm_state: 100
  truth: 100
  clock: 1000
topics:                             # rename to route a stream elsewhere (HIL)
  vehicle_cmd: vehicle/cmd
  arm_cmd: arm/cmd
camera:
  format: jpeg
  jpeg_quality: 90
  # calibration_file: c615.yaml     # OpenCV or ROS calibration (YAML/JSON)
scene:
  triangle_center: auto             # or [u, v] in m on the wall
  tags: false                       # AprilTag 36h11 markers at the vertices
  texture_amplitude: 0.0
  distractor_lines: 0
  noise_sigma: 2.0
