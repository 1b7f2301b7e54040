# The shipped WSP test programme of `antislip rig`: rail conditions, two speeds and four faults. Each
# stop brakes at full service from 50 km/h (unless said otherwise), so that the programme runs in
# a few minutes. Every limit says where it comes from; none is taken from a standard: EN 15595
# names these figures (locked wheelsets, slides, air consumption, stopping-distance extension),
# but its text and limits were not available. The limits are this programme's, set from the
# figures of the reference controller (strategy root, lock-step) with a margin of about two.
name: WSP reference programme
cases:
  - name: dry
    description: clean dry rail (Polach's dry set), no contamination
    scenario: oil_spot
    changes: {run: {v0: 13.89}, patches: []}
    criteria:
      moving_locks: &no_lock
        max: 0
        unit: "1"
        source: "not from a standard: no wheelset locked with the coach above 1 m/s (EN 15595 detects locked wheelsets by wheel rotation monitoring; its criterion was not available)"
      stopping_distance_extension_pct:
        max: 0.5
        unit: "%"
        source: "not from a standard: dry rail must not lengthen the stop (root: 0 %)"
      air_consumption_l:
        max: 0.5
        unit: "l"
        source: "not from a standard: no venting on dry rail (root: 0 l)"
  - name: wet
    description: 100 m of wet rail (Polach's wet set, peak adhesion 0.23 to 0.27)
    scenario: oil_spot
    changes:
      run: {v0: 13.89}
      patches: [{name: wet rail, start_m: 0.0, length_m: 100.0, edge_m: 1.0, mu_0: 0.30, k_A: 0.30, k_S: 0.10, A: 0.40, B: 0.20}]
    criteria:
      moving_locks: *no_lock
      stopping_distance_extension_pct:
        max: 0.5
        unit: "%"
        source: "not from a standard: wet rail holds the 0.11 adhesion of full service braking, so the stop keeps its length (root: 0.006 %)"
  - name: leaves
    description: 20 m of leaf layer 30 m into the stop (mu_0 0.05, the tribology's mean of the leaves class)
    scenario: oil_spot
    changes:
      run: {v0: 13.89}
      patches: [{name: leaves, start_m: 30.0, length_m: 20.0, edge_m: 0.5, mu_0: 0.05}]
    criteria:
      moving_locks: *no_lock
      stopping_distance_extension_pct:
        max: 10
        unit: "%"
        source: "not from a standard: about twice root's 5.2 %"
      largest_slide_energy_kj:
        max: 15
        unit: "kJ"
        source: "not from a standard: about twice root's 6.9 kJ"
  - name: oil_spot
    description: the paper's 4.7 m oil spot, 30 m into the stop
    scenario: oil_spot
    changes: {run: {v0: 13.89}, patches: [{name: oil spot, start_m: 30.0, length_m: 4.7}]}
    criteria:
      moving_locks: *no_lock
      stopping_distance_extension_pct:
        max: 2
        unit: "%"
        source: "not from a standard: about twice root's 0.77 %"
      largest_slide_energy_kj:
        max: 3
        unit: "kJ"
        source: "not from a standard: about twice root's 1.5 kJ"
  - name: long_oil
    description: 80 m of oily rail from 20 m into the stop
    scenario: oily_section
    changes: {run: {v0: 13.89}, patches: [{name: oily section, start_m: 20.0, length_m: 80.0}]}
    criteria:
      moving_locks: *no_lock
      stopping_distance_extension_pct:
        max: 50
        unit: "%"
        source: "not from a standard: about twice root's 26 %"
      largest_slide_energy_kj:
        max: 70
        unit: "kJ"
        source: "not from a standard: about twice root's 35 kJ"
      air_consumption_l:
        max: 160
        unit: "l"
        source: "not from a standard: about twice root's 81 l"
  - name: random_contamination
    description: drawn wet, leaf and oil patches, 20 starts per km, seed 3
    scenario: random_contamination
    changes: {run: {v0: 13.89, seed: 3}, contamination: {rate_per_km: 20.0}}
    criteria:
      moving_locks: *no_lock
      stopping_distance_extension_pct:
        max: 10
        unit: "%"
        source: "not from a standard: about twice root's 5.5 %"
      largest_slide_energy_kj:
        max: 25
        unit: "kJ"
        source: "not from a standard: about twice root's 12.8 kJ"
  - name: oil_spot_30kmh
    description: the oil spot at 30 km/h, 15 m into the stop
    scenario: oil_spot
    changes: {run: {v0: 8.33}, patches: [{name: oil spot, start_m: 15.0, length_m: 4.7}]}
    criteria:
      moving_locks: *no_lock
      stopping_distance_extension_pct:
        max: 5
        unit: "%"
        source: "not from a standard: about twice root's 2.2 %"
      largest_slide_energy_kj:
        max: 3.5
        unit: "kJ"
        source: "not from a standard: about twice root's 1.7 kJ"
  - name: oil_spot_80kmh
    description: the paper's stop as shipped, 80 km/h, the oil spot 245 m into the stop
    scenario: oil_spot
    criteria:
      moving_locks: *no_lock
      stopping_distance_extension_pct:
        max: 2.5
        unit: "%"
        source: "not from a standard: about twice root's 1.2 %"
      largest_slide_energy_kj:
        max: 4
        unit: "kJ"
        source: "not from a standard: about twice root's 2.1 kJ"
      air_consumption_l:
        max: 40
        unit: "l"
        source: "not from a standard: about twice root's 18.5 l"
  - name: silent_unit
    description: axle 4's unit never answers (the axle that slides most on the oil spot); the oil spot 30 m into the stop
    scenario: oil_spot
    changes: {run: {v0: 13.89}, patches: [{name: oil spot, start_m: 30.0, length_m: 4.7}]}
    faults: [{kind: silent_unit, axle: 4}]
    criteria:
      failsafe_reaction_s:
        max: 0
        unit: "s"
        source: "not from a standard: a unit that is not there is fail-safe from the first step (the plant brakes its axle at p_h, without WSP)"
      stopping_distance_extension_pct:
        max: 2
        unit: "%"
        source: "not from a standard: as the oil_spot case; the three other axles keep their WSP"
  - name: speed_sensor_loss
    description: axle 4's wheel-speed sensor is lost 10 m into the stop, before the oil spot 30 m into it
    scenario: oil_spot
    changes: {run: {v0: 13.89}, patches: [{name: oil spot, start_m: 30.0, length_m: 4.7}]}
    faults: [{kind: speed_sensor_loss, axle: 4, x_m: 10.0}]
    criteria:
      sensor_loss_reaction_s:
        max: 0.01
        unit: "s"
        source: "not from a standard: a lost sensor is an invalid measurement, on which the unit brakes its axle at p_h without WSP from the next command on (root: 0 s)"
      moving_locks: *no_lock
      stopping_distance_extension_pct:
        max: 2
        unit: "%"
        source: "not from a standard: as the oil_spot case; the three other axles keep their WSP (root: 0.57 %)"
  - name: stuck_valve
    description: axle 1's WSP valve sticks on the oil spot (30 m into the stop) while its cylinder is still filling (about 1.35 bar)
    scenario: oil_spot
    changes: {run: {v0: 13.89}, patches: [{name: oil spot, start_m: 30.0, length_m: 4.7}]}
    faults: [{kind: stuck_valve, axle: 1, x_m: 21.0}]
    criteria:
      moving_locks: *no_lock
      stopping_distance_extension_pct:
        max: 25
        unit: "%"
        source: "not from a standard: a stuck valve costs at most its axle's braking: root's stop with axle 1 unbraked from the start, 25.4 % (root: 14.5 %)"
      largest_slide_energy_kj:
        max: 3
        unit: "kJ"
        source: "not from a standard: as the oil_spot case; the three other axles keep their WSP (root: 1.4 kJ)"
  - name: state_delay
    description: axle 4's state reaches its unit 10 control periods (0.1 s) late from 10 m into the stop, before the oil spot 30 m into it
    scenario: oil_spot
    changes: {run: {v0: 13.89}, patches: [{name: oil spot, start_m: 30.0, length_m: 4.7}]}
    faults: [{kind: state_delay, axle: 4, x_m: 10.0, periods: 10}]
    criteria:
      moving_locks: *no_lock
      stopping_distance_extension_pct:
        max: 2
        unit: "%"
        source: "not from a standard: as the oil_spot case; the unit acts on a state 0.1 s old (root: 0.90 %)"
      largest_slide_energy_kj:
        max: 3
        unit: "kJ"
        source: "not from a standard: as the oil_spot case (root: 1.5 kJ)"
      air_consumption_l:
        max: 10
        unit: "l"
        source: "not from a standard: about twice root's 4.6 l"
