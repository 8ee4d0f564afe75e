"""MADiff (Zhu et al. 2023) on the same plumbing as AMADP.

The one difference, kept here and nowhere else: agents meet through standard self-attention
(shared projections, softmax over agents, zero-initialised residual gate) on the bottleneck
*and* on every encoder skip feature before the decoder, instead of AMADP's adaptive attention
at the bottleneck only (eq. 21). Data, scheduler, return-conditioned classifier-free guidance,
inverse dynamics, decentralised execution (MADiff-D: each hunter samples the joint plan from its
own observation and keeps its own slice) and the evaluator are shared with
:mod:`covert_hunt.learn.amadp`, so a comparison measures the attention design alone.

Kept equal to AMADP for a fair comparison (and for this 2-core machine's budget), not to the
published MPE settings: network width, horizon, DDIM sampling and the replanning period (the
published MADiff replans every step; ``--opt replan_every=1`` does that at 8x the cost).
"""

from __future__ import annotations

from covert_hunt.learn import amadp
from covert_hunt.learn.amadp import AMADPConfig, AMADPLearner
from covert_hunt.learn.protocol import LearnerSpec

MADIFF = {"attention": "self", "attention_at": "bottleneck+skips"}
"""what MADiff changes of AMADP's presets (any option may still be overridden)"""

SPEC = LearnerSpec("madiff", AMADPConfig, amadp.PRESETS, lambda cfg, env_cfg: AMADPLearner(cfg, env_cfg, "madiff"),
                   defaults=MADIFF, sampling_options=amadp.SAMPLING_OPTIONS)
