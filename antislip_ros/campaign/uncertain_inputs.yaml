# The uncertain inputs of `antislip sensitivity`: each a scenario key (section.key; patches.*.key
# sets that key of every fixed patch of the scenario), the range it is varied over (inside the
# key's Spec range; see antislip_ros/core/*.py for unit, default and source of the default), the
# scale it is sampled on (linear, or log for ranges over a decade) and where the range comes from.
# An input the chosen scenario does not use (drawn patches when rate_per_km is 0 and the rate is
# not varied, recovery when recovery.enabled is 0, sensor quantisation and noise on true
# creepage) has no effect: its mu_star is 0.
inputs:
  - name: contamination_rate
    key: contamination.rate_per_km
    range: [0.0, 16.0]
    unit: 1/km
    source: "typical, not verified: none to twice random_contamination's autumn line (8 per km)"
  - name: patch_length_median
    key: contamination.length_median_m
    range: [5.0, 200.0]
    scale: log
    unit: m
    source: "typical, not verified: around the default 10-15 m up to the 50-200 m at which the
      review found the root - none ranking flips"
  - name: patch_length_spread
    key: contamination.length_log_sigma
    range: [0.5, 1.5]
    unit: "1"
    source: "typical, not verified: around the default 1.0 (90 % of patches 2 to 50 m long)"
  - name: fixed_patch_mu_0
    key: patches.*.mu_0
    range: [0.03, 0.10]
    unit: "1"
    source: "typical, not verified: no published oily Polach set; oil or leaf layers give peak
      adhesion of a few hundredths, below 0.1 (REFERENCE-DATA; the paper's oil spot 0.06)"
  - name: fixed_patch_B
    key: patches.*.B
    range: [0.1, 0.6]
    unit: s/m
    source: "Polach (2005): wet set B = 0.2, dry set 0.6 s/m; the lower end 0.1 typical, not
      verified (no oily set)"
  - name: oil_mu_0
    key: contamination.oil_mu_0
    range: [0.03, 0.10]
    unit: "1"
    source: "typical, not verified: as fixed_patch_mu_0 (class mean of a drawn oil patch)"
  - name: oil_B
    key: contamination.oil_B
    range: [0.1, 0.6]
    unit: s/m
    source: "Polach (2005) wet (0.2) to dry (0.6) falling friction; 0.1 typical, not verified"
  - name: leaves_mu_0
    key: contamination.leaves_mu_0
    range: [0.02, 0.10]
    unit: "1"
    source: "typical, not verified: leaf layers below 0.1, often a few hundredths (REFERENCE-DATA)"
  - name: wet_mu_0
    key: contamination.wet_mu_0
    range: [0.2, 0.4]
    unit: "1"
    source: "Polach (2005) wet set mu_0 = 0.30 (peak adhesion 0.23 to 0.27); +/- 0.1 typical,
      not verified"
  - name: cleaning_energy
    key: recovery.cleaning_energy
    range: [5000.0, 80000.0]
    scale: log
    unit: J/m
    source: "typical, not verified: a quarter to four times the default 20 kJ/m"
  - name: max_cleaned
    key: recovery.max_cleaned
    range: [0.1, 0.6]
    unit: "1"
    source: "typical, not verified: around the default 0.3"
  - name: vent_rate
    key: cylinder.vent_rate
    range: [500000.0, 2000000.0]
    unit: Pa/s
    source: "typical, not verified: half to twice the default 10 bar/s (dump from 3.8 bar in 0.2
      to 0.8 s)"
  - name: refill_rate
    key: cylinder.refill_rate
    range: [200000.0, 800000.0]
    unit: Pa/s
    source: "typical, not verified: the default 4 bar/s has no source; 2 to 8 bar/s as in the
      review"
  - name: valve_lag
    key: cylinder.time_constant
    range: [0.01, 0.1]
    scale: log
    unit: s
    source: "typical, not verified: valve and pipe lag around the default 0.03 s"
  - name: wheelset_inertia
    key: vehicle.J_wheelset
    range: [80.0, 150.0]
    unit: kg m^2
    source: "typical, not verified: about the default 110 kg m^2 of a wheelset with two discs
      (REFERENCE-DATA: derive it from the wheelset mass 1.4 to 1.9 t)"
  - name: initial_speed
    key: run.v0
    range: [22.22, 27.78]
    unit: m/s
    source: "chosen: the paper's 80 km/h up to 100 km/h (below about 75 km/h the stop ends
      before the oil spot at 245 m; above 100 km/h the shipped tracks' end_m of 800 m is too
      short)"
  - name: brake_demand
    key: run.demand_pressure
    range: [250000.0, 380000.0]
    unit: Pa
    source: "UIC full service 3.8 bar down to 2.5 bar (a partial service brake); chosen"
  - name: speed_quantum
    key: control.estimator.speed_resolution
    range: [0.0, 0.05]
    unit: m/s
    source: "typical, not verified: no quantisation up to five times the default 0.01 m/s (a
      phonic wheel of 90 teeth); acts only with --measurement estimated"
  - name: sensor_noise
    key: control.estimator.speed_noise
    range: [0.0, 0.05]
    unit: m/s
    source: "typical, not verified: none up to five times the 0.01 m/s of a 0.1 % tooth-pitch
      tolerance over the teeth of one 10 ms period at 80 km/h (the Spec's source); acts only with
      --measurement estimated"
