# Identification (section 6, forcing (28)): the paper's experiment, case 1:
# true h = 0.5, ωn² = 10.45, k_xy/m = 0.5; f = 1, ε = 2, zero initial state, tests at
# ω = 3 and 4 rad/s, each measured after 30 forcing periods.
/**:
  ros__parameters:
    mode: identify
    omega_n: 3.2326459750489227
    h: 0.5
    k_xy: 0.5
    eps: 2.0
    drive_amplitude: 1.0
    identify_omegas: [3.0, 4.0]
    identify_periods: 30.0
    samples_per_period: 64
    decimation: 64
    initial_state: [0.0, 0.0, 0.0, 0.0]
    batch_samples: 1000
