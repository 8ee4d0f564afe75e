# The alert-gated target (docs/model.md, "The alert-gated target"): a scenario where being heard
# costs the hunt. The target patrols unaware at 0.1 m/s, hearing only what its passive sonar gives
# (250 m), until its sequential detector raises an alarm on the hunters' transmissions; then it can
# sprint at 0.4 m/s (twice what it sustains, faster than the 0.3-m/s hunters) for 8 000 s of the
# episode's 10 000, and keeps up 0.2 m/s after. Play it with the best escape the package knows:
#   covert-hunt simulate --config configs/alert_gated.yaml --target gap-seeker --hunters greedy
covert:
  detector: sequential
  sequential_threshold: 6.9  # ln 1000: a target that pays for every false alarm with its sprint
evasion:
  gate: alarm
  patrol_speed: 0.1
  sprint_speed: 0.4
  sprint_budget: 8000.0
