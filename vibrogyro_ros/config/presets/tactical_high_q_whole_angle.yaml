# Preset, closed loop (docs/control.md), whole angle: the free pattern's energy and minor
# axis held; the angle is (8) of the pattern, the rate its derivative.
# The tactical high-Q device (tactical_high_q.yaml: 2 kHz, Q = 1e6, A = 2 µm); default loop
# bandwidth (251 rad/s, settled after 0.1 s); the closed loop does not wait 2/ε = 159 s.
# Error sources: the thermal noise, temperature model and seed of tactical_high_q.yaml; its
# pick-off noise and ADC are off here (their white angle noise would hide the thermal
# figures). For the device's readout copy tactical_high_q.yaml's pickoff_* and adc_* values in:
# the controller then reads them (docs/control.md, "In the pipeline").
/**:
  ros__parameters:
    mode: whole_angle
    omega_n: 12566.370614359172
    h: 0.0
    k_xy: 0.0
    eps: 0.012566370614359171
    samples_per_period: 32
    decimation: 32
    batch_samples: 3200
    rate_source: parameter
    omega_z: 0.0001256637061435917
    duration: 20.0
    temperature: 300.0
    mass: 1.0e-08
    thermal_noise: true
    noise_seed: 1
    reference_temperature: 300.0
    temperature_coeff_omega_n: -3.0e-05
    temperature_coeff_eps: 0.001
    initial_state: [2.0e-06, 0.0, 0.0, 0.0]
    control_amplitude: 2.0e-06
    control_samples_per_update: 32
    control_bandwidth: 0.0
    control_theta0: 0.0
