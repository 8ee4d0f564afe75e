"""Seconds-long smoke runs of the learning commands: collect -> train -> evaluate, train-evader."""

import json

from covert_hunt.cli import main

SHORT = ["--set", "world.max_steps=30"]


def test_collect_train_evaluate(tmp_path, capsys):
    data = tmp_path / "mixed.h5"
    assert main(["collect", "--tier", "mixed", "--episodes", "6", "--seed", "0", "--out", str(data),
                 "--target", "scripted", "--quiet", *SHORT]) == 0
    run = tmp_path / "amadp"
    assert main(["train", "amadp", "--dataset", str(data), "--preset", "quick", "--out", str(run),
                 "--target", "scripted", "--threads", "1", "--quiet",
                 "--opt", "train_steps=6", "--opt", "eval_every=3", "--opt", "eval_episodes=2",
                 "--opt", "sampling_steps=2"]) == 0
    assert (run / "checkpoint.pt").exists() and (run / "config.json").exists()
    assert "eval/success_rate" in (run / "metrics.csv").read_text()
    assert main(["evaluate", str(run), "--episodes", "2", "--target", "scripted", "--steps", "2"]) == 0
    metrics = json.loads((run / "eval" / "metrics.json").read_text())
    assert metrics["episodes"] == 2 and 0.0 <= metrics["success_rate"] <= 1.0
    for name in ("rollout.npz", "trajectory.png", "kl_per_step.png"):
        assert (run / "eval" / name).exists()
    # a planner's sampling options for one evaluation; any other option is a one-line error
    assert main(["evaluate", str(run), "--episodes", "2", "--target", "scripted", "--steps", "2",
                 "--plan-opt", "inverse_model=vehicle", "--plan-opt", "covert_guidance=50",
                 "--out", str(tmp_path / "vehicle")]) == 0
    recorded = json.loads((tmp_path / "vehicle" / "metrics.json").read_text())["policy_overrides"]
    assert recorded["plan_options"] == {"sampling_steps": 2, "inverse_model": "vehicle", "covert_guidance": "50"}
    capsys.readouterr()
    assert main(["evaluate", str(run), "--plan-opt", "train_steps=9"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "not sampling option" in err[0]
    # the flags are validated as their --plan-opt twins are
    for flag, needle in ((["--steps", "0"], "sampling_steps"), (["--steps", "100000"], "must not exceed"),
                         (["--replan-every", "0"], "replan_every")):
        assert main(["evaluate", str(run), "--episodes", "1", *flag]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and needle in err[0]


def test_madiff_trains_through_the_registry_and_evaluates(tmp_path, capsys):
    data = tmp_path / "e.h5"
    main(["collect", "--tier", "expert", "--episodes", "2", "--out", str(data), "--target", "scripted",
          "--quiet", *SHORT])
    run = tmp_path / "madiff"
    assert main(["train", "madiff", "--dataset", str(data), "--preset", "quick", "--out", str(run),
                 "--target", "scripted", "--threads", "1", "--quiet", "--opt", "train_steps=2",
                 "--opt", "eval_every=0"]) == 0
    meta = json.loads((run / "config.json").read_text())
    assert meta["algorithm"] == "madiff"
    hp = meta["hyperparameters"]
    assert (hp["attention"], hp["attention_at"]) == ("self", "bottleneck+skips")
    assert main(["evaluate", str(run), "--episodes", "2", "--target", "scripted", "--steps", "2"]) == 0
    assert json.loads((run / "eval" / "metrics.json").read_text())["algorithm"] == "madiff"
    # the run's environment changed for one evaluation: a rule, yes; what the hunters observe, no
    assert main(["evaluate", str(run), "--episodes", "2", "--target", "scripted", "--steps", "2",
                 "--set", "world.wall_block_distance=8", "--out", str(tmp_path / "strict")]) == 0
    strict = json.loads((tmp_path / "strict" / "metrics.json").read_text())
    assert strict["env_overrides"] == ["world.wall_block_distance=8"]
    capsys.readouterr()
    assert main(["evaluate", str(run), "--set", "world.num_hunters=4"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "world.num_hunters sizes the hunters' observation" in err[0]
    assert main(["evaluate", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "not a run folder" in err[0]


def test_train_missing_dataset_is_one_line(tmp_path, capsys):
    assert main(["train", "amadp", "--dataset", str(tmp_path / "nope.h5"), "--out", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("covert-hunt: error:") and "not found" in err[0]


def test_train_evader_smoke_and_resume(tmp_path, capsys):
    import json

    import numpy as np

    out = tmp_path / "evader"
    args = ["train-evader", "--steps", "300", "--out", str(out), "--quiet", *SHORT]
    assert main(args) == 0
    assert (out / "ddpg_evader.npz").exists()
    assert (out / "checkpoints" / "step_000000300.zip").exists()  # the end is a checkpoint
    # a longer rerun goes on from step 300 instead of starting again
    assert main(["train-evader", "--steps", "450", "--out", str(out), "--quiet", *SHORT]) == 0
    meta = json.loads(str(np.load(out / "ddpg_evader.npz")["meta"]))
    assert meta["resumed_from"] == 300 and meta["timesteps"] == 450
    assert sorted(p.name for p in (out / "checkpoints").glob("*.zip")) == ["step_000000450.zip"]
    assert main(["evaluate-evader", "--evader", str(out / "ddpg_evader.npz"), "--episodes", "2",
                 "--hunters", "greedy", *SHORT]) == 0
    capsys.readouterr()


def test_train_evader_on_another_base_and_a_mixed_resume_refused(tmp_path, capsys):
    """An evader can be a residual on the gap-seeker (the alert-gated scenario's target); a run
    folder trained one way is never continued another way."""
    import json

    import numpy as np

    from covert_hunt.config import EnvConfig
    from covert_hunt.policies.ddpg_evader import DDPGEvader
    from covert_hunt.policies.scripted_evader import GapSeekingEvader

    out = tmp_path / "evader"
    assert main(["train-evader", "--steps", "300", "--out", str(out), "--quiet", "--residual", "gap-seeker",
                 "--residual-scale", "0.5", *SHORT]) == 0
    meta = json.loads(str(np.load(out / "ddpg_evader.npz")["meta"]))
    assert meta["residual"] == "gap-seeker" and meta["residual_scale"] == 0.5
    assert isinstance(DDPGEvader(EnvConfig().override(SHORT[1:]), out / "ddpg_evader.npz").base, GapSeekingEvader)
    capsys.readouterr()
    assert main(["train-evader", "--steps", "450", "--out", str(out), "--quiet", *SHORT]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "other residual, residual_scale" in err[0] and "another --out" in err[0]
    assert main(["train-evader", "--steps", "450", "--out", str(out), "--quiet", "--residual", "gap-seeker",
                 "--residual-scale", "0.5", "--set", "world.max_steps=40"]) == 2
    assert "trained with another environment config" in capsys.readouterr().err
    assert sorted(p.name for p in (out / "checkpoints").glob("*.zip")) == ["step_000000300.zip"]  # kept
    assert main(["evaluate-evader", "--evader", str(out / "ddpg_evader.npz"), "--episodes", "2",
                 "--hunters", "greedy", "--targets", "ddpg", "gap-seeker", "--split", "validation", *SHORT]) == 0
    capsys.readouterr()


def test_seeds_evaluated_together(tmp_path, capsys):
    """`covert-hunt evaluate RUN RUN` plays both runs on the same episodes in one world, each
    into its own RUN/eval, with the metrics each would get alone."""
    data = tmp_path / "mixed.h5"
    assert main(["collect", "--tier", "mixed", "--episodes", "4", "--seed", "0", "--out", str(data),
                 "--target", "scripted", "--quiet", *SHORT]) == 0
    runs = [tmp_path / f"bc{s}" for s in (0, 1)]
    for s, run in enumerate(runs):
        assert main(["train", "bc", "--dataset", str(data), "--preset", "quick", "--out", str(run), "--quiet",
                     "--threads", "1", "--opt", "train_steps=5", "--opt", f"seed={s}", "--opt", "eval_every=0"]) == 0
    assert main(["evaluate", *map(str, runs), "--episodes", "3", "--target", "scripted", "--split", "validation"]) == 0
    assert "over 2 runs x 3 validation episodes" in capsys.readouterr().out
    together = [json.loads((run / "eval" / "metrics.json").read_text()) for run in runs]
    assert all(m["rollout_shared_by"] == 2 for m in together)
    for run, joint in zip(runs, together, strict=True):
        assert main(["evaluate", str(run), "--episodes", "3", "--target", "scripted", "--split", "validation",
                     "--out", str(run / "alone")]) == 0
        alone = json.loads((run / "alone" / "metrics.json").read_text())
        for key in ("success_rate", "violation_rate", "steps_to_capture_mean", "mean_return"):
            assert alone[key] == joint[key] or (alone[key] != alone[key] and joint[key] != joint[key]), key
    capsys.readouterr()
    assert main(["evaluate", *map(str, runs), "--out", str(tmp_path / "one")]) == 2
    assert "--out names one folder" in capsys.readouterr().err
