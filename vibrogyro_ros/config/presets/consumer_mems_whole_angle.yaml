# Preset, closed loop (docs/control.md), whole angle: the free pattern's energy and minor
# axis held; the angle is (8) of the pattern, the rate its derivative.
# The consumer MEMS device (consumer_mems.yaml: 20 kHz, Q = 5000, A = 1 µm); default loop
# bandwidth (2 % of the update rate: 2513 rad/s, settled after 0.01 s).
# Error sources: the thermal noise, temperature model and seed of consumer_mems.yaml; its
# pick-off noise and ADC are off here (their white angle noise would hide the thermal
# figures). For the device's readout copy consumer_mems.yaml's pickoff_* and adc_* values in:
# the controller then reads them (docs/control.md, "In the pipeline").
/**:
  ros__parameters:
    mode: whole_angle
    omega_n: 125663.70614359173
    h: 0.0
    k_xy: 0.0
    eps: 25.132741228718345
    samples_per_period: 32
    decimation: 32
    batch_samples: 3200
    rate_source: parameter
    omega_z: 0.25132741228718347
    duration: 2.0
    temperature: 300.0
    mass: 2.0e-09
    thermal_noise: true
    noise_seed: 1
    reference_temperature: 300.0
    temperature_coeff_omega_n: -3.0e-05
    temperature_coeff_eps: 0.001
    initial_state: [1.0e-06, 0.0, 0.0, 0.0]
    control_amplitude: 1.0e-06
    control_samples_per_update: 32
    control_bandwidth: 0.0
    control_theta0: 0.0
