# Preset, closed loop (docs/control.md), force-to-rebalance: drive y held at A, x nulled,
# the rate from the in-phase rebalance force.
# The paper's model device (paper_model.yaml: ωn = 3.23 rad/s, ε = 2 1/s, Q ≈ 1.6). Its loops need a
# bandwidth above the default 2 % of the update rate (0.065 rad/s, 25/ω_L = 387 s): 0.3 rad/s
# settles in 83 s of the 200 s.
# Error sources: the thermal noise, temperature model and seed of paper_model.yaml; its
# pick-off noise and ADC are off here (their white angle noise would hide the thermal
# figures). For the device's readout copy paper_model.yaml's pickoff_* and adc_* values in:
# the controller then reads them (docs/control.md, "In the pipeline").
/**:
  ros__parameters:
    mode: ftr
    omega_n: 3.2326459750489227
    h: 0.0
    k_xy: 0.0
    eps: 2.0
    samples_per_period: 32
    decimation: 32
    batch_samples: 320
    rate_source: parameter
    omega_z: 0.02
    duration: 200.0
    temperature: 300.0
    mass: 4.141947e-13
    thermal_noise: true
    noise_seed: 1
    reference_temperature: 300.0
    temperature_coeff_omega_n: 0.0
    temperature_coeff_eps: 0.0
    initial_state: [0.0, 0.15463, 0.0, 0.0]
    control_amplitude: 0.15463
    control_samples_per_update: 32
    control_bandwidth: 0.3
