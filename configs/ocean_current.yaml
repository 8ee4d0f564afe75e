# The paper's world with the ocean current on (MODEL.md: its "current" scenario): a
# Gauss-Markov speed and a random-walk direction that drift every vehicle. Sections and keys left
# out keep their defaults (`covert-hunt config --config configs/ocean_current.yaml` lists them all).
world:
  current: true
