# Preset: the paper's model units (Bugrov 2005), forced mode (eqs. 3-5).
# Source of every number:
#   omega_n^2 = 10.45 rad^2/s^2 and eps = 2 1/s, f = 1 m/s^2: the numerical experiment of the
#   paper, section 6 (digest section 6: f = 1, eps = 2, omega_n^2 = 10.45). The paper's
#   anisotropic suspension of that experiment (h = 0.5, k_xy = 0.5) is the identify mode
#   (config/identify.yaml); the forced mode needs the ideal suspension (26), so h = k_xy = 0.
#   Q = omega_n/eps = 1.62: a heavily damped model, settling time 28.5/eps = 14 s.
#   omega_z = 0.01 eps = 0.02 rad/s: well inside the linear branch |Omega_z| < sqrt(eps omega_n).
#   Noise in model units: there is no physical scale, so mass and temperature only set
#   k_B T / m = 1e-8 (model length^2 / time^2), i.e. a thermal rms displacement
#   sqrt(k_B T/(m omega_n^2)) = 3.1e-5, 2e-4 of the drive amplitude A = f/(eps omega_n) = 0.1547.
#   Thermal ARW sqrt(k_B T/(m A^2 omega Q)) = 2.83e-4 rad/sqrt(s); pick-off density 1e-5/sqrt(Hz)
#   (two-sided, docs/noise.md) gives a Cramer-Rao ARW of 9.1e-5 rad/sqrt(s).
#   initial_state: the exact periodic steady state at omega_z (core/noise.forced_steady_state),
#   so a run starts settled.
/**:
  ros__parameters:
    mode: forced
    omega_n: 3.2326459750489227
    h: 0.0
    k_xy: 0.0
    eps: 2.0
    samples_per_period: 32
    decimation: 32
    batch_samples: 320
    drive_amplitude: 1.0
    drive_omega: 0.0
    drive_phase: 0.0
    rate_source: parameter
    omega_z: 0.02
    initial_state: [-0.0030922042072761844, -0.1546102115469548, -1.2363871327925493e-06, -3.089731456680037e-05]
    duration: 200.0
    # --- physical parameters and error sources (sim_node's parameter names) ---
    temperature: 300.0
    mass: 4.141947e-13
    thermal_noise: true
    noise_seed: 1
    pickoff_position_density: 1.0e-5
    pickoff_velocity_density: 3.2326459750489227e-5
    adc_position_lsb: 0.0
    adc_velocity_lsb: 0.0
    adc_position_full_scale: 0.0
    adc_velocity_full_scale: 0.0
    drive_amplitude_noise: 0.0
    drive_phase_noise: 0.0
    drive_noise_hold: 256
    reference_temperature: 300.0
    temperature_coeff_omega_n: 0.0
    temperature_coeff_eps: 0.0
