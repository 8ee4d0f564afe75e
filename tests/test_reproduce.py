"""The reproduction pipeline at toy scale: stages cached by config, resumption after a kill gives
the same table, Ray workers on the loopback interface retry a killed job."""

import json
import os
import subprocess
import sys
from dataclasses import dataclass
from types import SimpleNamespace

import numpy as np
import pytest

from covert_hunt.cli import main
from covert_hunt.config import ConfigError
from covert_hunt.experiments.presets import make_plan
from covert_hunt.experiments.reproduce import reproduce
from covert_hunt.experiments.runner import run_jobs
from covert_hunt.experiments.stages import config_hash, dataset_file, mark_done
from covert_hunt.rows import Row

TINY = {"train_steps": 6, "eval_every": 3, "eval_episodes": 2, "checkpoint_every": 2, "sampling_steps": 2}
TINY_MLP = {k: v for k, v in TINY.items() if k != "sampling_steps"}
TIMING = ("train_time_min", "decision_latency_ms")


def tiny_plan(algorithms=("amadp", "bc")):
    overrides = TINY if "amadp" in algorithms else TINY_MLP
    return make_plan("quick", seeds=1, algorithms=algorithms, algo_overrides=overrides,
                     env_overrides=["world.max_steps=20"], episodes=2, dataset_episodes=4)


def table(results) -> str:
    """The results without wall-clock columns, as text (so NaN equals NaN)."""
    return json.dumps([{k: v for k, v in row.items() if not k.startswith(TIMING)} for row in results["rows"]])


def test_interrupted_reproduce_resumes_to_the_same_table(tmp_path):
    plan = tiny_plan()
    full = reproduce(plan, tmp_path / "a", progress=False)
    assert reproduce(plan, tmp_path / "b", progress=False, stop_after=3) == {"interrupted": True}
    assert not (tmp_path / "b" / "results.json").exists()
    stage = next((tmp_path / "b" / "stages").glob("train-*"))
    before_kill = json.loads((stage / "run" / "train_time.json").read_text())["wall_time_s_total"]
    resumed = reproduce(plan, tmp_path / "b", progress=False)
    assert table(resumed) == table(full)
    # the stage reports its training over both sessions, not only the resumed part
    total = json.loads((stage / "run" / "train_time.json").read_text())["wall_time_s_total"]
    assert json.loads((stage / "done.json").read_text())["train_time_s"] == total > before_kill > 0
    for name in ("fig3a_hunt.png", "fig3b_kl_per_step.png", "fig3c_success_rate.png", "hunt.gif"):
        assert (tmp_path / "a" / "figures" / name).stat().st_size > 0
    curve = resumed["per_seed"][0]["curve"]
    assert [s for s, _ in curve] == [3, 6]  # the periodic evaluations survived the interruption
    assert not list(tmp_path.rglob("rollout.snapshot"))  # every finished evaluation removed its snapshot

    # a rerun finds every stage done and changes nothing
    markers = sorted((tmp_path / "a" / "stages").glob("*/done.json"))
    before = [m.stat().st_mtime_ns for m in markers]
    again = reproduce(plan, tmp_path / "a", progress=False)
    assert [m.stat().st_mtime_ns for m in markers] == before
    assert table(again) == table(full)


def test_plan_errors_are_one_line():
    with pytest.raises(ConfigError, match="unknown reproduce preset"):
        make_plan("huge")
    with pytest.raises(ConfigError, match="seeds"):
        make_plan("quick", seeds=0)
    with pytest.raises(ConfigError, match="belong to none"):
        reproduce(make_plan("quick", algo_overrides={"trian_steps": 3}), "/nonexistent/never-written")


def test_plan_is_typed_and_its_environment_parsed_once():
    plan = make_plan("quick", seeds=2, env_overrides=["world.num_obstacles=2"], algorithms=("bc",))
    assert plan.env_config is plan.env_config and plan.env_config.world.num_obstacles == 2
    assert plan.dataset.tier == "mixed" and plan.env == ("world.max_steps=120", "world.num_obstacles=2")
    assert json.loads(json.dumps(plan.to_dict()))["algorithms"] == ["bc"]
    with pytest.raises(ConfigError, match="num_obstacle"):
        make_plan("quick", env_overrides=["world.num_obstacle=2"])
    # each preset names its learners: the paper's adds %BC, the floor the learners are held to
    assert Row.parse("bc:top_fraction=0.8") in make_plan("paper").algorithms
    assert Row.parse("bc:top_fraction=0.8") not in make_plan("quick").algorithms


def test_config_hash_ignores_key_order_and_sees_values():
    assert config_hash({"a": 1, "b": [1, 2]}) == config_hash({"b": [1, 2], "a": 1})
    assert config_hash({"a": 1}) != config_hash({"a": 2})


def test_a_reproduction_folder_names_its_one_finished_dataset(tmp_path):
    with pytest.raises(ConfigError, match="does not exist"):
        dataset_file(tmp_path / "nowhere")
    with pytest.raises(ConfigError, match="no finished dataset stage"):
        dataset_file(tmp_path)
    (tmp_path / "stages" / "dataset-aaaa").mkdir(parents=True)      # unfinished: not a dataset yet
    with pytest.raises(ConfigError, match="no finished dataset stage"):
        dataset_file(tmp_path)
    mark_done(tmp_path / "stages" / "dataset-bbbb", {})
    assert dataset_file(tmp_path) == tmp_path / "stages" / "dataset-bbbb" / "dataset.h5"
    assert dataset_file(tmp_path / "stages" / "dataset-bbbb" / "done.json").name == "done.json"  # a file as given
    mark_done(tmp_path / "stages" / "dataset-cccc", {})
    with pytest.raises(ConfigError, match="2 dataset stages"):
        dataset_file(tmp_path)


def test_reproduce_cli_quick_preset_end_to_end(tmp_path, capsys):
    """The real quick preset (what `make demo` runs), one seed, two learners."""
    out = tmp_path / "quick"
    assert main(["reproduce", "--preset", "quick", "--seeds", "1", "--algorithms", "omar", "amadp",
                 "--out", str(out), "--quiet", "--publish", str(tmp_path / "docs")]) == 0
    rows = json.loads((out / "results.json").read_text())["rows"]
    assert [r["algorithm"] for r in rows] == ["amadp", "omar", "covert (scripted)", "greedy (scripted)"]
    published = (tmp_path / "docs" / "results.md").read_text()
    # one row in the table and one in the harder setting's (the ocean current)
    assert published.count("| amadp | package default") == 2 and "Harder setting `current`" in published
    results = json.loads((out / "results.json").read_text())
    assert [r["algorithm"] for r in results["settings"]["current"]] == [r["algorithm"] for r in results["evidence"]]
    evidence = results["evidence"]
    for row in evidence:  # bootstrap intervals of rates never leave [0, 1]
        assert row["episodes"] == 8
        for key in ("success", "strict_success"):
            assert 0.0 <= row[key]["low"] <= row[key]["value"] <= row[key]["high"] <= 1.0
    assert (out / "figures" / "performance_profiles.png").is_file()
    # republishing replaces the report and keeps the history kept below it by hand
    published = tmp_path / "docs" / "results.md"
    published.write_text(published.read_text() + "\n## History\n\nAn older table.\n")
    assert main(["reproduce", "--preset", "quick", "--seeds", "1", "--algorithms", "omar", "amadp",
                 "--out", str(out), "--quiet", "--publish", str(tmp_path / "docs")]) == 0
    text = published.read_text()
    assert text.count("| amadp | package default") == 2 and text.endswith("## History\n\nAn older table.\n")
    assert (tmp_path / "docs" / "figures" / "fig3c_success_rate.png").exists()
    assert "results:" in capsys.readouterr().out


@dataclass
class FlakyJob:
    name: str
    value: int
    marker: str


def flaky_job(job):
    """Dies (the whole worker process) on its first attempt, succeeds when retried."""
    if not os.path.exists(job.marker):
        open(job.marker, "w").close()
        os._exit(1)
    listening = subprocess.run(["ss", "-ltnp"], capture_output=True, text=True).stdout
    return {"value": job.value * 2, "listening": listening}


@pytest.mark.skipif(sys.platform != "linux", reason="checks Linux sockets with ss")
def test_ray_workers_listen_on_loopback_and_retry_killed_jobs(tmp_path):
    import ray.cloudpickle

    ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])
    specs = [FlakyJob(f"job{v}", v, str(tmp_path / f"m{v}")) for v in (1, 2)]
    results = run_jobs(flaky_job, specs, workers=2, progress=False)
    assert [r["value"] for r in results] == [2, 4]
    ray_sockets = [line for line in results[0]["listening"].splitlines()
                   if any(p in line for p in ("raylet", "gcs_server", "ray::"))]
    assert ray_sockets, "expected Ray's servers in ss output"
    for line in ray_sockets:
        local = line.split()[3]
        assert local.startswith(("127.0.0.1:", "[::ffff:127.0.0.1]:")), line


def test_report_only_reports_finished_jobs_and_lists_the_rest(tmp_path):
    plan = tiny_plan(algorithms=("bc",))
    reproduce(plan, tmp_path, progress=False)
    wider = make_plan("quick", seeds=2, algorithms=("bc",), algo_overrides=TINY_MLP,
                      env_overrides=["world.max_steps=20"], episodes=2, dataset_episodes=4)
    results = reproduce(wider, tmp_path, progress=False, report_only=True)
    assert results["rows"][0]["seeds"] == 1
    # the evidence table counts the seeds that contributed, and its intervals stay in [0, 1]
    row = results["evidence"][0]
    assert row["seeds"] == 1 and 0.0 <= row["success"]["low"] <= row["success"]["high"] <= 1.0
    assert "| bc | trained policy | 1 × 2 |" in (tmp_path / "results.md").read_text()
    assert results["session"]["missing"] == ["bc/seed1", "bc [current]/seed1"]  # its setting row too
    assert "Partial report" in (tmp_path / "results.md").read_text()
    with pytest.raises(ConfigError, match="no finished training job"):
        reproduce(tiny_plan(algorithms=("omar",)), tmp_path, progress=False, report_only=True)


def test_algorithm_variants_are_rows_of_their_own(tmp_path):
    plan = tiny_plan(algorithms=("amadp", "amadp:attention=off"))
    results = reproduce(plan, tmp_path, progress=False)
    assert [r["algorithm"] for r in results["rows"][:2]] == ["amadp", "amadp:attention=off"]
    ablated = json.loads(next((tmp_path / "stages").glob("train-amadp-attention-off-s0-*/run/config.json"))
                         .read_text())
    assert ablated["hyperparameters"]["attention"] == "off"
    with pytest.raises(ConfigError, match="amadp has no option"):
        reproduce(tiny_plan(algorithms=("amadp:atention=off",)), tmp_path / "x", progress=False)
    with pytest.raises(ConfigError, match="unknown algorithm"):
        make_plan("quick", algorithms=("amadpp:attention=off",))
    with pytest.raises(ConfigError, match="must look like key=value"):
        make_plan("quick", algorithms=("amadp:off",))


def test_stages_depend_on_the_evader_weights_and_resolved_defaults(tmp_path):
    from covert_hunt.experiments.reproduce import _resolved_config, target_identity
    from covert_hunt.policies.ddpg_evader import shipped_weights

    copy = tmp_path / "evader.npz"
    copy.write_bytes(shipped_weights().read_bytes())
    assert target_identity("ddpg")["target_sha256"] == target_identity(f"ddpg:{copy}")["target_sha256"]
    copy.write_bytes(shipped_weights().read_bytes() + b"\0")
    assert target_identity("ddpg")["target_sha256"] != target_identity(f"ddpg:{copy}")["target_sha256"]
    assert target_identity("scripted") == {"target": "scripted"}
    with pytest.raises(ConfigError, match="not found"):
        target_identity(f"ddpg:{tmp_path / 'missing.npz'}")
    plan = make_plan("paper")
    resolved = _resolved_config(plan, Row("macql"), {}, seed=1)
    assert resolved["seed"] == 1 and "cql_alpha" in resolved  # defaults, not just overrides, are hashed


def test_ray_runner_reports_the_progress_of_running_jobs(tmp_path):
    """While no job finishes, the runner prints each running job's last checkpointed step."""
    from covert_hunt.experiments.runner import _report_progress
    from covert_hunt.jsonio import write_json

    lines = []

    class Bar:
        def write(self, text):
            lines.append(text)

    prog = tmp_path / "run" / "progress.json"
    prog.parent.mkdir()
    specs = [SimpleNamespace(name="amadp/seed0", progress_file=str(prog)), SimpleNamespace(name="bc/seed0"),
             SimpleNamespace(name="omar/seed0", progress_file=str(tmp_path / "missing.json"))]
    seen = {}
    _report_progress(Bar(), specs, seen)
    assert lines == []                                   # nothing checkpointed yet
    write_json(prog, {"step": 2000, "train_steps": 20000})
    _report_progress(Bar(), specs, seen)
    _report_progress(Bar(), specs, seen)                 # unchanged: said once
    assert lines == ["  amadp/seed0: step 2000 of 20000"]
    # an evaluation stage: its rollout snapshot's progress
    from covert_hunt.evaluation.snapshot import FILENAME as SNAPSHOT
    from covert_hunt.evaluation.snapshot import progress_path

    stage = tmp_path / "guard-amadp-s0"
    stage.mkdir()
    specs.append(SimpleNamespace(name="amadp+guard/seed0", dir=str(stage)))
    write_json(progress_path(stage / SNAPSHOT), {"decision": 120, "ended": 35, "episodes": 200})
    _report_progress(Bar(), specs, seen)
    assert lines[-1] == "  amadp+guard/seed0: evaluating: decision 120, 35 of 200 episodes ended"
    # a training job's +guard twin, evaluated by the same worker after it: reported under its name
    twin = tmp_path / "guard-bc-s0"
    twin.mkdir()
    specs[1].guard = SimpleNamespace(name="bc+guard/seed0", dir=str(twin))
    write_json(progress_path(twin / SNAPSHOT), {"decision": 40, "ended": 3, "episodes": 200})
    _report_progress(Bar(), specs, seen)
    assert lines[-1] == "  bc+guard/seed0: evaluating: decision 40, 3 of 200 episodes ended"
    # a finished training waiting in the queue (an @ row reads it) is not reported again
    done_stage = tmp_path / "train-amadp-s1"
    (done_stage / "run").mkdir(parents=True)
    write_json(done_stage / "run" / "progress.json", {"step": 20000, "train_steps": 20000})
    write_json(done_stage / "done.json", {})
    said = len(lines)
    _report_progress(Bar(), [SimpleNamespace(name="amadp/seed1", dir=str(done_stage),
                                             progress_file=str(done_stage / "run" / "progress.json"))], seen)
    assert len(lines) == said


KILLED_DRIVER = """
import sys, time
from pathlib import Path
from types import SimpleNamespace
from covert_hunt.experiments.runner import run_jobs

def slow(job):
    Path(job.marker).write_text("running")
    time.sleep(300)

if __name__ == "__main__":
    run_jobs(slow, [SimpleNamespace(name=f"j{i}", marker=f"{sys.argv[1]}/m{i}") for i in range(2)],
             workers=2, progress=False)
"""


@pytest.mark.skipif(sys.platform != "linux", reason="reads /proc")
def test_a_sigkilled_driver_leaves_no_ray_process_behind(tmp_path):
    """Ray's agents outlive a SIGKILLed driver by a minute, its busy workers longer; the watcher
    takes them all down within seconds (experiments/reaper.py)."""
    import signal
    import time

    from covert_hunt.experiments.reaper import _stat, descendants

    script = tmp_path / "driver.py"
    script.write_text(KILLED_DRIVER)
    driver = subprocess.Popen([sys.executable, str(script), str(tmp_path)])
    deadline = time.monotonic() + 120
    while not all((tmp_path / f"m{i}").exists() for i in range(2)):
        assert time.monotonic() < deadline and driver.poll() is None, "the jobs never started"
        time.sleep(0.2)
    time.sleep(1.5)  # the watcher records the driver's descendants every second
    ray_processes = {pid: start for pid, start in descendants(driver.pid).items()}
    assert len(ray_processes) >= 5  # GCS, raylet, agents, two workers, the watcher
    driver.send_signal(signal.SIGKILL)
    driver.wait()

    def alive():
        return [pid for pid, start in ray_processes.items() if (st := _stat(pid)) is not None and st[1] == start]

    deadline = time.monotonic() + 15
    while alive() and time.monotonic() < deadline:
        time.sleep(0.2)
    assert alive() == []


def test_guarded_stages_depend_on_the_guard_revision(tmp_path, monkeypatch):
    from covert_hunt.experiments import reproduce as rep

    plan = make_plan("quick", algorithms=("bc",), guard="covert")
    args = ({"tier": "mixed"}, "data.h5", {"target": "scripted"}, "scripted", tmp_path, 1, None, False)
    before = rep._train_jobs(plan, *args)[0]
    refs_before = {j.name: j.dir for j in rep._reference_jobs(plan, {}, {"target": "scripted"}, "scripted", tmp_path)}
    monkeypatch.setattr(rep, "GUARD_REVISION", "a later guard")
    after = rep._train_jobs(plan, *args)[0]
    refs_after = {j.name: j.dir for j in rep._reference_jobs(plan, {}, {"target": "scripted"}, "scripted", tmp_path)}
    assert before.dir == after.dir and before.guard.dir != after.guard.dir  # training kept, +guard redone
    assert refs_before["covert"] == refs_after["covert"] and refs_before["covert+guard"] != refs_after["covert+guard"]
    # a change to the noise filter re-evaluates the noisy guarded stages only
    noisy = make_plan("quick", algorithms=("bc",), guard="covert", env_overrides=["sensing.target_noise=10"])
    noisy_before, plain_before = rep._train_jobs(noisy, *args)[0].guard.dir, after.guard.dir
    monkeypatch.setattr(rep, "NOISY_REVISION", "a later filter")
    assert rep._train_jobs(noisy, *args)[0].guard.dir != noisy_before
    assert rep._train_jobs(plan, *args)[0].guard.dir == plain_before


def test_sampling_rows_evaluate_the_same_trained_run(tmp_path):
    row = "amadp@inverse_model=vehicle,covert_guidance=50"
    plan = tiny_plan(algorithms=("amadp", row))
    results = reproduce(plan, tmp_path, progress=False)
    assert [r["algorithm"] for r in results["rows"][:2]] == ["amadp", row]
    assert len(list((tmp_path / "stages").glob("train-*"))) == 1  # one training, two rows
    stage = next((tmp_path / "stages").glob("eval-amadp-at-*-s0-*"))
    recorded = json.loads((stage / "eval" / "metrics.json").read_text())["policy_overrides"]
    assert recorded["plan_options"] == {"inverse_model": "vehicle", "covert_guidance": "50"}
    guarded = make_plan("paper", algorithms=(row,), guard="covert").algorithms
    assert [str(r) for r in guarded] == [row, "amadp+guard@inverse_model=vehicle,covert_guidance=50"]
    for bad, match in (("bc@inverse_model=vehicle", "bc has no sampling options"),
                       ("amadp@horizon=32", "not sampling option"),
                       ("amadp@inverse_model=model", "inverse_model"), ("amadp@", "no sampling option")):
        with pytest.raises(ConfigError, match=match):
            make_plan("quick", algorithms=(bad,))


def test_fig3b_puts_guarded_rows_in_a_panel_of_their_own(tmp_path):
    import matplotlib.image

    from covert_hunt.viz.figures import kl_comparison_figure

    kl, active = np.full((30, 4), 0.01), np.ones((30, 4), bool)
    traces = {"bc": (kl, active), "covert (scripted)": (kl / 10, active)}
    kl_comparison_figure(traces, 0.0032, 20.0, tmp_path / "one.png")
    kl_comparison_figure({**traces, "bc+guard": (kl / 5, active)}, 0.0032, 20.0, tmp_path / "two.png")
    one, two = (matplotlib.image.imread(tmp_path / name) for name in ("one.png", "two.png"))
    assert two.shape[1] > 1.8 * one.shape[1]  # side by side: as they act | inside the guard


def test_variants_of_one_learner_never_share_a_line_style():
    from covert_hunt.viz.figures import variant_styles

    styles = variant_styles(["amadp", "madiff", "amadp", "amadp", "bc", "bc"],
                            [False, False, True, True, False, True])
    assert styles[0] == styles[1] == styles[4] == "-"  # a learner's own row is solid
    assert len({styles[0], styles[2], styles[3]}) == 3  # AMADP, attention=self, attention=off
    assert styles[5] == styles[2]  # the first variant of each learner: the same dash


def test_a_second_pipeline_into_one_folder_is_refused_naming_the_first(tmp_path):
    from covert_hunt.files import folder_lock

    plan = make_plan("quick", seeds=1, algorithms=["bc"])
    with folder_lock(tmp_path, "running a reproduction into", name=".reproduce.lock"):
        with pytest.raises(ConfigError, match=f"process {os.getpid()} is running a reproduction into"):
            reproduce(plan, tmp_path, progress=False)
    assert not (tmp_path / "plan.json").exists()  # refused before any work


@pytest.mark.parametrize("algorithms, publish, needle", [
    (["bc:hiden_dim=8"], None, "bc has no option"),
    (["bc"], "file", "is a file"),
])
def test_bad_rows_and_publish_targets_are_refused_before_any_stage(tmp_path, algorithms, publish, needle):
    target = None
    if publish:
        target = tmp_path / "results.md"
        target.write_text("precious")
    with pytest.raises(ConfigError, match=needle):  # a bad row already when the plan is made
        reproduce(make_plan("quick", seeds=1, algorithms=algorithms), tmp_path / "out", progress=False,
                  publish=target)
    assert not (tmp_path / "out" / "stages").exists()
    if publish:
        assert target.read_text() == "precious"


def test_status_counts_the_stages_done_and_estimates_the_rest_from_them(tmp_path, capsys):
    from covert_hunt.experiments.status import plan_status

    plan = tiny_plan(algorithms=("bc",))
    before = plan_status(plan, tmp_path)["total"]
    assert before["done"] == 0 and before["unestimated"] == before["stages"] > 0  # nothing timed yet
    reproduce(plan, tmp_path, progress=False)
    wider = make_plan("quick", seeds=2, algorithms=("bc",), algo_overrides=TINY_MLP,
                      env_overrides=["world.max_steps=20"], episodes=2, dataset_episodes=4)
    files = sorted((p, p.stat().st_mtime_ns) for p in tmp_path.rglob("*"))
    status = plan_status(wider, tmp_path)
    assert sorted((p, p.stat().st_mtime_ns) for p in tmp_path.rglob("*")) == files  # it writes nothing
    rows = {r["row"]: r for r in status["rows"]}
    assert rows["bc"]["done"] == 1 and rows["bc"]["stages"] == 2
    assert rows["bc"]["left_s"] == pytest.approx(rows["bc"]["spent_s"])  # seed 1 estimated as seed 0 took
    assert status["total"]["unestimated"] == 0
    capsys.readouterr()
    main(["reproduce", "--preset", "quick", "--seeds", "2", "--algorithms", "bc", "--out", str(tmp_path),
          "--opt", "train_steps=7", "--status"])  # another plan: none of its stages done
    out = capsys.readouterr().out.splitlines()
    assert out[1].split()[:2] == ["bc", "0/2"] and out[-1].startswith("0 of ")


def test_the_paper_ablations_train_three_seeds_beside_five():
    plan = make_plan("paper")
    assert plan.seeds == 5
    assert plan.seeds_of(Row.parse("amadp:attention=off")) == 3 and plan.seeds_of(Row.parse("amadp")) == 5
    assert make_plan("paper", seeds=2).seeds_of(Row.parse("amadp:attention=self")) == 2
    # named on their own, they are still the table's ablation rows: three seeds, no +guard twin
    named = make_plan("paper", algorithms=["amadp", "amadp:attention=off"])
    assert named.seeds_of(Row.parse("amadp:attention=off")) == 3 and named.seeds_of(Row.parse("amadp")) == 5
    assert [str(r) for r in named.algorithms] == ["amadp", "amadp+guard", "amadp:attention=off"]


def test_the_alert_gated_preset_is_the_scenario_config_against_the_gap_seeker():
    from pathlib import Path

    from covert_hunt.config import EnvConfig

    plan = make_plan("alert-gated")
    config = Path(__file__).resolve().parents[1] / "configs" / "alert_gated.yaml"
    assert plan.env_config == EnvConfig.from_yaml(config)
    assert plan.target == "gap-seeker" and plan.seeds == 3 and plan.episodes == 200
    assert make_plan("alert-gated", target="ddpg").target == "ddpg" and make_plan("paper").target == "ddpg"


def test_an_evaluation_cut_after_a_snapshot_resumes_to_the_same_table(tmp_path, monkeypatch):
    """A stage's evaluation ended by a kill right after one of its snapshots: rerun, it continues
    from the snapshot and the table is the uninterrupted one."""
    import importlib

    from covert_hunt.evaluation import snapshot

    rollout = importlib.import_module("covert_hunt.evaluation.rollout")  # the module (the package exports its function)
    plan = tiny_plan(algorithms=("bc",))
    full = reproduce(plan, tmp_path / "a", progress=False)
    saved, real = [], snapshot.save

    def save_then_die(path, state, progress=None):
        real(path, state, progress)
        saved.append(path)
        if len(saved) == 5:
            raise KeyboardInterrupt  # the session ends here
    monkeypatch.setattr(rollout, "SNAPSHOT_EVERY_S", 0.0)
    monkeypatch.setattr(snapshot, "save", save_then_die)
    with pytest.raises(KeyboardInterrupt):
        reproduce(plan, tmp_path / "b", progress=False)
    assert saved[-1].is_file()
    monkeypatch.setattr(snapshot, "save", real)
    resumed = reproduce(plan, tmp_path / "b", progress=False)
    assert table(resumed) == table(full)
    stage = saved[-1].parent
    assert json.loads((stage / "eval" / "metrics.json").read_text())["resumed_at_decision"] > 0


def test_the_report_checks_the_baselines_against_bc(tmp_path):
    """The claims table carries the baselines' checks (docs/baselines.md) for the rows the plan ran."""
    results = reproduce(tiny_plan(algorithms=("bc", "omar")), tmp_path, progress=False)
    claims = {c["claim"]: c for c in results["claims"]}
    assert claims["B: OMAR vs BC"]["row"] == "omar" and claims["B: OMAR vs BC"]["other"] == "bc"
    assert "B: IQL vs BC" not in claims  # a row the plan did not run
    assert "the baselines' checks (B)" in (tmp_path / "results.md").read_text()
