"""Physics: vehicle dynamics (eq. 1-2), the acoustic channel (eq. 3-5), covertness (eq. 6-11).

Pure functions and one batched integrator; nothing here knows about the game.
"""
