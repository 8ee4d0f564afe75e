# The paper's world with the target sensed imperfectly: each hunter's sonar measures the target's
# position with 10 m of Gaussian error per axis, the formation fuses the three measurements of a
# decision (sigma 5.8 m), and one decision's measurement in twenty is lost. Every policy observes
# the target so, the covert guard included (docs/model.md, "Sensing").
sensing:
  target_noise: 10.0
  target_sensors: 3
  dropout: 0.05
