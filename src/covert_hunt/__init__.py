"""covert-hunt: multi-AUV target hunting under covert acoustic communication.

Layers, data flowing one way: ``physics`` (dynamics, channel, covertness) -> ``world``
(batched simulator core and the game's rules) -> ``env`` (PettingZoo / Gymnasium adapters) ->
``policies`` (scripted controllers, learners) -> ``evaluation`` -> ``cli``.
"""

__version__ = "0.1.0"
