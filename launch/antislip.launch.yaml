# The node graph of `antislip run` for ROS 2 launch:
#   ros2 launch antislip_ros antislip.launch.yaml strategy:=adaptive seed:=3
#   ros2 launch antislip_ros antislip.launch.yaml mode:=realtime external_controller:=2
# The same executables, node names, parameters and remaps as antislip_ros.graph.graph_nodes
# (test/test_launch_file.py checks it). Every node runs the built-in scenario (the paper's
# oil-spot stop) with the strategy, seed and measurement of the arguments. Required: plant,
# track_tribology, distributor_valve and a controller per axle (ours, or an outside one for
# external_controller); the recorder is optional (record). The launch ends with the plant.
launch:
  - arg:
      name: strategy
      default: "root"
      description: >-
        anti-slip control strategy of every axle controller (control.strategy), a strategy of
        antislip_ros/core/strategies.py such as root, exponential, three_tact, adaptive or none;
        the nodes refuse another name
  - arg:
      name: seed
      default: "1"
      description: >-
        seed of the track tribology realisation (run.seed)
  - arg:
      name: measurement
      default: "true"
      description: >-
        controller inputs: true creepage, or estimated from the wheel speeds (control.measurement)
      choice:
        - value: "true"
        - value: "estimated"
  - arg:
      name: mode
      default: "lockstep"
      description: >-
        the plant's timing_mode: lockstep (deterministic) or realtime (wall clock)
      choice:
        - value: "lockstep"
        - value: "realtime"
  - arg:
      name: namespace
      default: ""
      description: >-
        ROS namespace of every node ('' = the root namespace)
  - arg:
      name: record
      default: "true"
      description: >-
        start the mcap_recorder, and have the plant wait for it
      choice:
        - value: "true"
        - value: "false"
  - arg:
      name: output
      default: "runs"
      description: >-
        directory the recording (a rosbag2 bag directory) goes into
  - arg:
      name: bag_name
      default: ""
      description: >-
        name of the bag directory under output ('' = antislip_<date>-<time>)
  - arg:
      name: external_controller
      default: "0"
      description: >-
        axle whose controller is left out, for an outside controller to serve it (0 = none)
      choice:
        - value: "0"
        - value: "1"
        - value: "2"
        - value: "3"
        - value: "4"
  - arg:
      name: command_timeout
      default: "1.0"
      description: >-
        wall time [s] a controller may stay silent before its axle goes fail-safe
  - arg:
      name: discovery_timeout
      default: "60.0"
      description: >-
        wall time [s] the plant waits for every participant before step 0
  - node:
      pkg: antislip_ros
      exec: track_tribology
      name: track_tribology
      namespace: $(var namespace)
      output: screen
      param:
        - name: control.strategy
          value: "'$(var strategy)'"
        - name: run.seed
          value: $(var seed)
        - name: control.measurement
          value: "'$(var measurement)'"
        - name: use_sim_time
          value: true
  - node:
      pkg: antislip_ros
      exec: distributor_valve
      name: distributor_valve
      namespace: $(var namespace)
      output: screen
      param:
        - name: control.strategy
          value: "'$(var strategy)'"
        - name: run.seed
          value: $(var seed)
        - name: control.measurement
          value: "'$(var measurement)'"
        - name: use_sim_time
          value: true
  - node:
      pkg: antislip_ros
      exec: axle_controller
      name: axle_controller_1
      namespace: $(var namespace)
      output: screen
      if: "$(eval '$(var external_controller) != 1')"
      param:
        - name: control.strategy
          value: "'$(var strategy)'"
        - name: run.seed
          value: $(var seed)
        - name: control.measurement
          value: "'$(var measurement)'"
        - name: use_sim_time
          value: true
        - name: axle
          value: 1
  - node:
      pkg: antislip_ros
      exec: axle_controller
      name: axle_controller_2
      namespace: $(var namespace)
      output: screen
      if: "$(eval '$(var external_controller) != 2')"
      param:
        - name: control.strategy
          value: "'$(var strategy)'"
        - name: run.seed
          value: $(var seed)
        - name: control.measurement
          value: "'$(var measurement)'"
        - name: use_sim_time
          value: true
        - name: axle
          value: 2
  - node:
      pkg: antislip_ros
      exec: axle_controller
      name: axle_controller_3
      namespace: $(var namespace)
      output: screen
      if: "$(eval '$(var external_controller) != 3')"
      param:
        - name: control.strategy
          value: "'$(var strategy)'"
        - name: run.seed
          value: $(var seed)
        - name: control.measurement
          value: "'$(var measurement)'"
        - name: use_sim_time
          value: true
        - name: axle
          value: 3
  - node:
      pkg: antislip_ros
      exec: axle_controller
      name: axle_controller_4
      namespace: $(var namespace)
      output: screen
      if: "$(eval '$(var external_controller) != 4')"
      param:
        - name: control.strategy
          value: "'$(var strategy)'"
        - name: run.seed
          value: $(var seed)
        - name: control.measurement
          value: "'$(var measurement)'"
        - name: use_sim_time
          value: true
        - name: axle
          value: 4
  - node:
      pkg: antislip_ros
      exec: mcap_recorder
      name: mcap_recorder
      namespace: $(var namespace)
      output: screen
      if: $(var record)
      param:
        - name: output_dir
          value: "'$(var output)'"
        - name: bag_name
          value: "'$(var bag_name)'"
  - node:
      pkg: antislip_ros
      exec: plant
      name: plant
      namespace: $(var namespace)
      output: screen
      on_exit: shutdown
      param:
        - name: control.strategy
          value: "'$(var strategy)'"
        - name: run.seed
          value: $(var seed)
        - name: control.measurement
          value: "'$(var measurement)'"
        - name: use_sim_time
          value: false
        - name: timing_mode
          value: "'$(var mode)'"
        - name: recorder
          value: $(var record)
        - name: command_timeout
          value: "$(eval 'float($(var command_timeout))')"
        - name: discovery_timeout
          value: "$(eval 'float($(var discovery_timeout))')"
