# Rate mode (free oscillation, time-varying rate, eq. 22): ωn = 2π·100 Hz, 32 samples per
# period, an elliptic start (h0 != 0, so x²+y² never vanishes), Ωz(t) = 2 sin(2π·0.5 t) rad/s.
/**:
  ros__parameters:
    mode: rate
    omega_n: 628.3185307179587
    eps: 0.0
    samples_per_period: 32
    decimation: 32
    initial_state: [1.0e-6, 0.0, 0.0, 3.141592653589793e-4]
    duration: 4.0
    batch_samples: 320
    profile: sine
    amplitude: 2.0
    frequency: 0.5
    offset: 0.0
    knot_spacing: 0.02
    lookahead: 0.5
