# Preset: a tactical/navigation-grade high-Q MEMS gyroscope in physical (SI) units, forced
# mode, open loop, mode matched. Where the numbers come from:
#   resonance 2 kHz and Q = 1e6: the silicon quadruple mass gyroscope (Prikhodko, Zotov, Trusov
#   & Shkel, "Sub-degree-per-hour silicon MEMS rate sensor with 1 million Q-factor",
#   Transducers 2011, pp. 2809-2812: Q above 1 million at ~2 kHz, as recalled; the same group's
#   "What is MEMS gyrocompassing? Comparative analysis of maytagging and carouseling", JMEMS
#   22(6):1257, 2013, doi:10.1109/JMEMS.2013.2282936, reports a vacuum-packaged QMG with an
#   isotropic Q of 1.2 million and 0.2 deg/h bias instability: checked against a stored
#   abstract).
#   Mass 10 ug and drive amplitude A = 2 um: chosen so that the thermomechanical ARW
#   sqrt(k_B T/(m A^2 omega Q)) at 300 K is 2.87e-6 rad/sqrt(s) = 0.0099 deg/sqrt(h), the ~0.01
#   deg/sqrt(h) of a tactical device (tactical grade 0.5-0.05, navigation grade < 0.001 deg/sqrt(h):
#   Norouzpour-Shirazi, "Interface circuits and systems for inertial sensors", IEEE Sensors 2013
#   tutorial, slide 2, checked against a stored copy; the Transducers paper's figures are
#   as recalled). A heavier mass lowers the thermal limit (N ~ 1/sqrt(m)).
#   eps = omega_n/Q = 0.01257 1/s: the sense envelope's time constant 2/eps = 159 s, so this
#   open-loop device shows its thermal ARW (slope -1/2) only at tau >> 159 s; below it the
#   thermal Allan curve rises as sqrt(tau) (core/limits.adev_thermal). Settling from rest takes
#   28.5/eps = 2270 s: initial_state is the exact steady state at omega_z, so runs start settled.
#   drive_amplitude f = A eps omega_n = 3.158e-4 m/s^2.
#   Pick-off 2 pm/sqrt(Hz): with the high Q its Cramer-Rao ARW is 8.9e-9 rad/sqrt(s), negligible.
#   ADC: 20 bit over +-4 um. Temperature coefficients as for silicon (see consumer_mems.yaml).
#   omega_z = 0.01 eps = 1.2566e-4 rad/s (25.9 deg/h).
/**:
  ros__parameters:
    mode: forced
    omega_n: 12566.370614359172
    h: 0.0
    k_xy: 0.0
    eps: 0.012566370614359171
    samples_per_period: 32
    decimation: 32
    batch_samples: 3200
    drive_amplitude: 0.0003158273408348594
    drive_omega: 0.0
    drive_phase: 0.0
    rate_source: parameter
    omega_z: 0.0001256637061435917
    initial_state: [-3.998400639744102e-08, -1.999200319872051e-06, -1.8957578598388576e-13, -4.737498891737307e-12]
    duration: 20.0
    # --- physical parameters and error sources (sim_node's parameter names) ---
    temperature: 300.0
    mass: 1.0e-8
    thermal_noise: true
    noise_seed: 1
    pickoff_position_density: 2.0e-12
    pickoff_velocity_density: 2.5132741228718344e-08
    adc_position_lsb: 7.62939453125e-12
    adc_velocity_lsb: 9.587379924285257e-08
    adc_position_full_scale: 4.0e-6
    adc_velocity_full_scale: 0.050265482457436686
    drive_amplitude_noise: 0.0
    drive_phase_noise: 0.0
    drive_noise_hold: 256
    reference_temperature: 300.0
    temperature_coeff_omega_n: -30.0e-6
    temperature_coeff_eps: 1.0e-3
