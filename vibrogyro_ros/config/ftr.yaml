# Force-to-rebalance (closed loop, docs/control.md): ωn = 2π·100 Hz, ε = 2 1/s (Q ≈ 314);
# the drive loop (PLL + AGC) holds y at 1 µm, the rebalance loop nulls x, and the in-phase
# rebalance force is the rate. Loop bandwidth 30 rad/s (the estimates leave out the first
# 25/ω_L ≈ 0.83 s); y starts at its set point. Ωz(t) = 2 sin(2π·0.25 t) rad/s.
/**:
  ros__parameters:
    mode: ftr
    omega_n: 628.3185307179587
    eps: 2.0
    samples_per_period: 32
    decimation: 32
    initial_state: [0.0, 1.0e-6, 0.0, 0.0]
    duration: 3.0
    batch_samples: 320
    control_amplitude: 1.0e-6
    control_samples_per_update: 32
    control_bandwidth: 30.0
    profile: sine
    amplitude: 2.0
    frequency: 0.25
    offset: 0.0
    knot_spacing: 0.02
    lookahead: 0.5
