"""Bad command lines and damaged files, tried as a hostile new user would: each is refused with one
line on stderr and exit 2 (130 for an interrupt), never a traceback, never a silent result, and
loading a file never runs code. ``python tests/test_hostile_inputs.py`` prints the table."""

from __future__ import annotations

import json
import shutil
import sys
from pathlib import Path

import h5py
import pytest
import torch

from covert_hunt import cli
from covert_hunt.config import EnvConfig
from covert_hunt.data.collect import collect_to_file
from covert_hunt.learn.registry import learner

SHORT = ["--set", "world.max_steps=20"]


class _Payload:
    def __init__(self, path):
        self.path = str(path)

    def __reduce__(self):
        return (open, (self.path, "w"))


def _edit_attr(path: Path, key: str, edit) -> Path:
    with h5py.File(path, "r+") as f:
        value = f.attrs[key]
        f.attrs[key] = edit(value.decode() if isinstance(value, bytes) else str(value))
    return path


def _bigger_arena(text: str) -> str:
    cfg = json.loads(text)
    cfg["world"]["arena_size"] = 2400.0
    return json.dumps(cfg)


def build_cases(root: Path) -> list[tuple[str, list[str], int, str]]:
    """(what, argv, expected exit code, a phrase the one-line message holds), with the files they
    need made under ``root``."""
    root.mkdir(parents=True, exist_ok=True)
    cfg = EnvConfig().override(["world.max_steps=20"])
    data = root / "mixed.h5"
    collect_to_file(cfg, "mixed", 6, 0, data, target="scripted")
    run = root / "bc"
    bc = learner("bc")
    tiny = bc.make_config("quick", train_steps=6, eval_every=0, checkpoint_every=3, batch_size=32, hidden_dim=16)
    bc.train(_dataset(data), tiny, run, target="scripted", progress=False)
    unfinished = root / "bc-unfinished"
    bc.train(_dataset(data), tiny, unfinished, target="scripted", progress=False, stop_after=3)
    hostile = root / "bc-hostile"
    shutil.copytree(run, hostile)
    state = torch.load(hostile / "checkpoint.pt", weights_only=True)
    state["extra"]["payload"] = _Payload(root / "pwned")
    torch.save(state, hostile / "checkpoint.pt")
    empty = root / "bc-empty"
    shutil.copytree(run, empty)
    (empty / "config.json").write_text("")
    edited = {name: _edit_attr(shutil.copy(data, root / f"{name}.h5"), key, edit)
              for name, key, edit in (("arena", "config", _bigger_arena), ("tier", "tier", lambda v: "expert"),
                                      ("notjson", "config", lambda v: "{oops"))}
    truncated = root / "truncated.h5"
    truncated.write_bytes(data.read_bytes()[: data.stat().st_size // 2])
    binary = root / "binary.yaml"
    binary.write_bytes(b"\x89PNG\r\n\x1a\n\xff\xfe")
    publish_file = root / "results.md"
    publish_file.write_text("keep me")
    sims = {}
    for name, extra in (("a", []), ("b", ["--set", "world.arena_size=1400"])):
        sims[name] = root / f"sim-{name}"
        assert cli.main(["simulate", "--episodes", "2", "--out", str(sims[name]), "--no-gif", "--quiet",
                         *SHORT, *extra]) == 0
    return [
        ("config file not UTF-8", ["simulate", "--config", str(binary), "--out", str(root / "x")], 2, "not UTF-8"),
        ("config file missing", ["simulate", "--config", str(root / "none.yaml")], 2, "not found"),
        ("value out of range", ["simulate", "--set", "world.arena_size=50"], 2, "arena_size"),
        ("hunters start outside the arena", ["simulate", "--set", "world.start_spread=900"], 2, "start circle"),
        ("obstacle larger than the arena", ["simulate", "--set", "world.obstacle_radius_min=4000", "--set",
                                            "world.obstacle_radius_max=5000"], 2, "under half the arena"),
        ("unknown split", ["simulate", "--split", "train"], 2, "invalid choice"),
        ("a guard option moved to the sensing model",
         ["simulate", "--guard", "covert", "--guard-opt", "target_noise=10"], 2, "use --set sensing.target_noise=10"),
        ("sensing dropout out of range", ["simulate", "--set", "sensing.dropout=1.5"], 2, "sensing.dropout"),
        ("dataset: config attribute edited", ["dataset-info", str(edited["arena"])], 2, "'config' attribute was"),
        ("dataset: tier attribute edited", ["dataset-info", str(edited["tier"])], 2, "'tier' attribute was"),
        ("dataset: config attribute not JSON", ["dataset-info", str(edited["notjson"])], 2, "not JSON"),
        ("dataset: truncated", ["dataset-info", str(truncated)], 2, "truncated or corrupt"),
        ("train on an edited dataset", ["train", "bc", "--dataset", str(edited["arena"]), "--out",
                                        str(root / "t"), "--quiet"], 2, "'config' attribute was"),
        ("checkpoint with a code payload", ["evaluate", str(hostile), "--episodes", "1"], 2, "weights-only"),
        ("unfinished run", ["evaluate", str(unfinished), "--episodes", "1"], 2, "trained 3 of 6 steps"),
        ("run whose config.json is empty", ["evaluate", str(empty), "--episodes", "1"], 2, "not valid JSON"),
        ("not a run folder", ["evaluate", str(root), "--episodes", "1"], 2, "not a run folder"),
        ("sampling flag on an MLP run", ["evaluate", str(run), "--steps", "2"], 2, "diffusion planners only"),
        ("misspelled learner option in reproduce", ["reproduce", "--preset", "quick", "--algorithms",
                                                    "bc:hiden_dim=8", "--out", str(root / "r1"), "--quiet"],
         2, "bc has no option"),
        ("--publish names a file", ["reproduce", "--preset", "quick", "--algorithms", "bc", "--out",
                                    str(root / "r2"), "--publish", str(publish_file), "--quiet"], 2, "is a file"),
        ("compare: other environments", ["compare", "--base", str(sims["a"]), "--other", str(sims["b"])], 2,
         "environments differ"),
        ("compare: missing folder", ["compare", "--base", str(sims["a"]), "--other", str(root / "nowhere")], 2,
         "is missing"),
        ("zero episodes", ["collect", "--episodes", "0", "--out", str(root / "z.h5")], 2, ">= 1"),
    ]


def _dataset(path):
    from covert_hunt.data.schema import read_dataset

    return read_dataset(path)


@pytest.fixture(scope="module")
def cases(tmp_path_factory):
    root = tmp_path_factory.mktemp("hostile")
    return root, build_cases(root)


def test_every_hostile_case_is_one_line_and_runs_nothing(cases, capsys):
    root, table = cases
    for what, argv, code, phrase in table:
        capsys.readouterr()
        got = cli.main(argv)
        err = capsys.readouterr().err.strip().splitlines()
        assert got == code, f"{what}: exit {got}, {err}"
        assert len(err) == 1 and phrase in err[0] and "Traceback" not in err[0], f"{what}: {err}"
    assert not (root / "pwned").exists()  # the payload never ran
    assert (root / "results.md").read_text() == "keep me"
    assert not (root / "r1" / "stages").exists() and not (root / "r2" / "stages").exists()


if __name__ == "__main__":  # the table of the closing note
    import contextlib
    import io
    import tempfile

    root = Path(tempfile.mkdtemp())
    print("| case | exit | message |\n|---|---|---|")
    for what, argv, _, _ in build_cases(root):
        err = io.StringIO()
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            code = cli.main(argv)
        line = err.getvalue().strip().splitlines()
        print(f"| {what} | {code} | {line[-1][:150] if line else ''} |")
    print(f"\ncode executed: {int((root / 'pwned').exists())}", file=sys.stderr)
