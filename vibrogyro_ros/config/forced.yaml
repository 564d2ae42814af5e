# Forced mode (eqs. 3-5): y driven at ωn = 2π·100 Hz with f = 1 m/s², ε = 20 1/s
# (settles to 1e-5 in 28.5/ε ≈ 1.42 s, linear range |Ωz| < sqrt(ε ωn) ≈ 112 rad/s), constant
# Ωz = 1.5 rad/s.
/**:
  ros__parameters:
    mode: forced
    omega_n: 628.3185307179587
    eps: 20.0
    samples_per_period: 32
    decimation: 32
    drive_amplitude: 1.0
    drive_omega: 0.0
    initial_state: [0.0, 0.0, 0.0, 0.0]
    duration: 3.0
    batch_samples: 320
    profile: constant
    value: 1.5
    knot_spacing: 0.05
    lookahead: 0.5
