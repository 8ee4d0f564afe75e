# The target listens with a sequential detector (CUSUM of the radiometer's log-likelihood ratios)
# instead of judging every step on its own (eq. 7-8): the robustness check of docs/guard.md.
covert:
  detector: sequential
