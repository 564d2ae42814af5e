# The ARW and bias-instability spread of 100 consumer-MEMS gyroscopes (docs/campaigns.md):
# the consumer_mems preset (20 kHz, Q = 5000, 2 ug, thermal + pick-off noise, 16-bit ADC),
# each device drawn from fabrication and packaging tolerances, its estimator left at the
# nominal values (an uncalibrated device), 4 s of simulated record each.
mode: forced
base: consumer_mems
duration: 4.0
devices: 100
seed: 2026
chunk: 1.0
settle: 0.5           # the drawn damping's transient (2/eps = 80 ms) is over by then
vary:
  mass: {dist: normal, rel_std: 0.05}                          # proof mass, +-5 % (1 sigma)
  eps: {dist: lognormal, sigma: 0.2, target: sim}              # Q spread of the vacuum package
  pickoff_position_density: {dist: lognormal, sigma: 0.3}      # readout noise, device to device
  temperature: {dist: uniform, low: 297.0, high: 303.0, target: sim}  # +-3 K around 300 K
keep:
  allan_curve: true
