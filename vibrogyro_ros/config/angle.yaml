# Angle mode (free oscillation, eq. 8): a line oscillation along x, the case turning at
# Ωz(t) = 3 sin(2π·0.25 t) rad/s; the pattern angle gives the rotation angle.
/**:
  ros__parameters:
    mode: angle
    omega_n: 628.3185307179587
    eps: 0.0
    samples_per_period: 32
    decimation: 32
    initial_state: [1.0e-6, 0.0, 0.0, 0.0]
    duration: 4.0
    batch_samples: 320
    profile: sine
    amplitude: 3.0
    frequency: 0.25
    offset: 0.0
    knot_spacing: 0.02
    lookahead: 0.5
