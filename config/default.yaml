# ROS parameters of the default scenario (the paper's oil-spot stop) for every node of the graph:
#   ros2 run antislip_ros plant --ros-args --params-file <share>/antislip_ros/config/default.yaml
# Each value's unit, source and allowed range are in its parameter descriptor and in
# antislip_ros/core. Only the scenario is here, under /**: node settings (timing_mode, axle,
# use_sim_time, ...) have their defaults in code and are given with -p NAME:=VALUE, which a
# node's own section in a parameter file would beat. control.q is left out: each strategy's
# defaults apply, so -p control.strategy:=NAME gets NAME's own q; track.base_* likewise, so
# -p track.dry_set:=NAME gets the dry set's own values. Written by
# `python -m antislip_ros.nodes.scenario_params` from the built-in scenario (test/test_nodes.py
# checks that the two agree).
/**:
  ros__parameters:
    scenario_file: ''
    run:
      v0: 22.22
      dt: 0.01
      substeps: 4
      max_time: 120.0
      seed: 1
      demand_pressure: 380000.0
      demand_start: 0.0
    vehicle:
      m_body: 35200.0
      m_bogie: 3200.0
      m_wheelset: 1600.0
      J_wheelset: 110.0
      wheel_radius: 0.46
      axle_spacing: 2.5
      bogie_distance: 19.0
      h_body: 1.8
      h_secondary: 0.9
      h_bogie: 0.6
      k_guidance: 10000000.0
      c_guidance: 25000.0
      k_secondary: 5000000.0
      c_secondary: 50000.0
      resistance_c0: 0.0015
      resistance_c2: 2.5e-06
      load_sigma: 0.05
      load_correlation_length: 2.0
    brake:
      pad_friction: 0.35
      friction_radius: 0.25
      discs_per_axle: 2
      return_pressure: 20000.0
      clamp_gain: 0.050278
      static_hold: 1.0
      pad_friction_low: 0.38
      pad_friction_high: 0.32
      pad_speed: 55.56
      pad_friction_static: 0.4
      pad_model: constant
    distributor:
      p_max: 380000.0
      filling_time: 4.0
      release_time: 17.0
    cylinder:
      volume: 0.0015
      vent_rate: 1000000.0
      refill_rate: 400000.0
      time_constant: 0.03
      model: linear
    valves:
      vent_area: 5.0265e-05
      fill_area: 1.9635e-05
      discharge_coefficient: 0.8
      switch_delay: 0.015
      min_pulse: 0.02
      band: 10000.0
    supply:
      volume: 0.15
      initial_pressure: 500000.0
      brake_pipe_pressure: 500000.0
      full_service_reduction: 150000.0
      choke_area: 3.142e-06
      choke_discharge_coefficient: 0.8
      model: none
    adhesion:
      contact_stiffness_N: 9700000.0
      v_min: 0.1
      sliding_floor: 0.08
      sliding_model: polach
    track:
      start_m: -40.0
      end_m: 800.0
      grid_step_m: 0.5
      correlation_length_m: 10.0
      sigma_mu_0: 0.08
      sigma_k_A: 0.1
      sigma_k_S: 0.1
      sigma_A: 0.0
      sigma_B: 0.0
      dry_set: polach
    contamination:
      rate_per_km: 0.0
      from_m: 0.0
      length_median_m: 10.0
      length_log_sigma: 1.0
      edge_m: 0.5
      shape_log_sigma: 0.1
      share_wet: 0.5
      share_leaves: 0.3
      share_oil: 0.2
      share_soap: 0.0
      wet_mu_0: 0.3
      wet_k_A: 0.3
      wet_k_S: 0.1
      wet_A: 0.4
      wet_B: 0.2
      wet_mu_0_log_sigma: 0.15
      leaves_mu_0: 0.05
      leaves_k_A: 0.3
      leaves_k_S: 0.1
      leaves_A: 0.4
      leaves_B: 0.2
      leaves_mu_0_log_sigma: 0.4
      oil_mu_0: 0.06
      oil_k_A: 0.3
      oil_k_S: 0.1
      oil_A: 0.4
      oil_B: 0.2
      oil_mu_0_log_sigma: 0.25
      soap_mu_0: 0.08
      soap_k_A: 0.3
      soap_k_S: 0.1
      soap_A: 0.4
      soap_B: 0.2
      soap_mu_0_log_sigma: 0.1
    recovery:
      enabled: 0
      cleaning_energy: 20000.0
      max_cleaned: 0.3
      cell_m: 0.25
    patches:
      '0':
        name: oil spot
        start_m: 245.0
        length_m: 4.7
        edge_m: 0.1
        mu_0: 0.06
        k_A: 0.3
        k_S: 0.1
        A: 0.4
        B: 0.2
    control:
      strategy: root
      measurement: 'true'
      safety_timer_s: 7.0
      estimator:
        wheel_radius: 0.46
        speed_resolution: 0.01
        speed_noise: 0.0
        max_ref_decel: 1.8
        min_ref_decel: 0.3
        decel_margin: 0.02
        decel_filter_time: 0.3
        min_speed: 0.5
        acc_filter_time: 0.02
