# The paper's test case (Zobory and Bekefi, section 5): a stop braking of a four-axle disc-braked
# passenger coach over a 4.7 m long oil spot on the rails. Every key not given takes the default
# documented in antislip_ros/core (unit, source, range): see `antislip simulate --help`.
run:
  v0: 22.22        # 80 km/h
  seed: 1
patches:
  - name: oil spot
    start_m: 245.0
    length_m: 4.7
control:
  strategy: root
