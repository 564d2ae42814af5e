# Whole angle (closed loop, docs/control.md): ωn = 2π·100 Hz, ε = 2 1/s (Q ≈ 314); the
# energy loop holds the free pattern's √E at 1 µm against the damping, the quadrature loop
# its minor axis at 0, the PLL the carrier; the angle is (8) of the controlled pattern and
# the rate its derivative. Loop bandwidth 30 rad/s; the pattern starts along x (θ0 = 0).
# Ωz(t) = 2 sin(2π·0.25 t) rad/s.
/**:
  ros__parameters:
    mode: whole_angle
    omega_n: 628.3185307179587
    eps: 2.0
    samples_per_period: 32
    decimation: 32
    initial_state: [1.0e-6, 0.0, 0.0, 0.0]
    duration: 3.0
    batch_samples: 320
    control_amplitude: 1.0e-6
    control_samples_per_update: 32
    control_bandwidth: 30.0
    control_theta0: 0.0
    profile: sine
    amplitude: 2.0
    frequency: 0.25
    offset: 0.0
    knot_spacing: 0.02
    lookahead: 0.5
