# Settings of the vision service in deploy/sim.yaml.
source: topic         # the sim's camera/image
backend: lsd
reference: topic      # match detected lines to the s_d of controller/reference
