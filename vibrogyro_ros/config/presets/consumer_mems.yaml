# Preset: a consumer-grade MEMS vibratory gyroscope in physical (SI) units, forced mode,
# open loop, mode matched. Where the numbers come from:
#   mass 2 ug, resonance 20 kHz, Q = 5000, drive amplitude A = 1 um: the consumer-grade
#   ranges (a few ug, 10-30 kHz, Q 1e3-1e4, um drive), typical of vacuum-packaged silicon tuning-fork
#   and frame gyros (Acar & Shkel, "MEMS Vibratory Gyroscopes: Structural Approaches to Improve
#   Robustness", Springer 2009, ISBN 978-1-4419-3489-5 (softcover), ch. 2 and 6).
#   eps = omega_n/Q = 25.13 1/s; drive_amplitude f = A eps omega_n = 3.158 m/s^2 (y drive force
#   per unit mass at resonance).
#   Thermomechanical ARW sqrt(k_B T/(m A^2 omega Q)) at 300 K = 5.74e-5 rad/sqrt(s) = 0.197 deg/sqrt(h)
#   (Leland, "Mechanical-thermal noise in MEMS gyroscopes", IEEE Sensors J. 5(3):493-500, 2005,
#   doi:10.1109/JSEN.2005.844538; derivation and factor in core/limits.py). Consumer datasheets
#   quote 0.1-0.5 deg/sqrt(h) (e.g. a rate noise density of 0.005 deg/s/sqrt(Hz) = 0.3 deg/sqrt(h)
#   in the InvenSense MPU-6050 product specification, rev. 3.4, 2013, table 6.1 "at 10 Hz";
#   the same table gives its mechanical frequencies as 24-36 kHz). Leland's title, journal,
#   pages and doi, Hopcroft et al.'s and the Kim et al. abstract below are checked against
#   stored copies; Acar & Shkel's title, ISBN and scope against a stored listing, its year and
#   chapter numbers as recalled.
#   Pick-off: 2 pm/sqrt(Hz) (two-sided) on x, y (a capacitive readout resolving ~1 aF/sqrt(Hz) at
#   dC/dx ~ 0.5 uF/m; order of magnitude, device specific): Cramer-Rao ARW 3.6e-5 rad/sqrt(s) =
#   0.122 deg/sqrt(h); total 0.23 deg/sqrt(h). Velocity pick-off: the same relative resolution
#   (x omega_n).
#   ADC: 16 bit over +-2 um (LSB 6.1e-11 m), velocities over +-2 um x omega_n.
#   Temperature: omega_n -30 ppm/K (silicon, Young's-modulus TCE ~ -60 ppm/K: Hopcroft, Nix &
#   Kenny, "What is the Young's modulus of silicon?", JMEMS 19(2):229-238, 2010,
#   doi:10.1109/JMEMS.2009.2039697); damping +1e-3/K (Q falling ~0.1 %/K, an order of magnitude
#   below the "up to 1 % change of Q per deg C" shown for encapsulated resonators by B. Kim,
#   C. M. Jha, T. White, R. N. Candler, M. Hopcroft et al., "Temperature dependence of quality
#   factor in MEMS resonators", IEEE MEMS 2006, doi:10.1109/MEMSYS.2006.1627868).
#   omega_z = 0.01 eps = 0.251 rad/s (14.4 deg/s); initial_state: the exact steady state there.
/**:
  ros__parameters:
    mode: forced
    omega_n: 125663.70614359173
    h: 0.0
    k_xy: 0.0
    eps: 25.132741228718345
    samples_per_period: 32
    decimation: 32
    batch_samples: 3200
    drive_amplitude: 3.1582734083485944
    drive_omega: 0.0
    drive_phase: 0.0
    rate_source: parameter
    omega_z: 0.25132741228718347
    initial_state: [-1.9992003198720486e-08, -9.99600159936025e-07, -1.0045090087085341e-10, -2.5102680127626276e-09]
    duration: 2.0
    # --- physical parameters and error sources (sim_node's parameter names) ---
    temperature: 300.0
    mass: 2.0e-9
    thermal_noise: true
    noise_seed: 1
    pickoff_position_density: 2.0e-12
    pickoff_velocity_density: 2.5132741228718347e-07
    adc_position_lsb: 6.103515625e-11
    adc_velocity_lsb: 7.669903939428207e-06
    adc_position_full_scale: 2.0e-6
    adc_velocity_full_scale: 0.25132741228718347
    drive_amplitude_noise: 0.0
    drive_phase_noise: 0.0
    drive_noise_hold: 256
    reference_temperature: 300.0
    temperature_coeff_omega_n: -30.0e-6
    temperature_coeff_eps: 1.0e-3
