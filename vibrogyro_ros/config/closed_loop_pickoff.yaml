# Pick-off noise and a 16-bit ADC for the closed-loop examples (config/ftr.yaml and
# config/whole_angle.yaml: ωn = 2π·100 Hz, A = 1 µm), layered over either:
#   vibrogyro run --mode ftr --params-file vibrogyro_ros/config/closed_loop_pickoff.yaml
# The controller in sim_node reads exactly the noisy, quantized samples that
# mass_state_batch carries (docs/control.md, "In the pipeline"). White noise of 1e-12 m/√Hz
# on x and y and ω times that on ẋ and ẏ (two-sided; 5.7e-11 m a sample, 1e-5 of A an
# update), an ADC of 1e-10 m (ω·1e-10 m/s) a step saturating at ±3.2 µm (±3.2 µm·ω).
/**:
  ros__parameters:
    noise_seed: 7
    pickoff_position_density: 1.0e-12
    pickoff_velocity_density: 6.283185307179587e-10
    adc_position_lsb: 1.0e-10
    adc_velocity_lsb: 6.283185307179587e-08
    adc_position_full_scale: 3.2e-6
    adc_velocity_full_scale: 2.0106192982974678e-03
