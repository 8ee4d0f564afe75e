import pickle

import pytest

from covert_hunt.config import ConfigError
from covert_hunt.experiments.presets import PRESETS, make_plan
from covert_hunt.learn.registry import ALGORITHMS, REGISTRY, check_row, learner, plans
from covert_hunt.rows import Row


def test_a_row_reads_and_writes_what_users_type():
    row = Row.parse("amadp+guard:attention=off@inverse_model=learned,covert_guidance=0")
    assert (row.learner, row.guarded) == ("amadp", True)
    assert row.training_options == {"attention": "off"}
    assert row.sampling_options == {"inverse_model": "learned", "covert_guidance": "0"}
    assert str(row.trained) == "amadp:attention=off"
    assert str(row.unguarded) == "amadp:attention=off@inverse_model=learned,covert_guidance=0"
    assert str(Row.parse("amadp:attention=off").with_guard()) == "amadp+guard:attention=off"
    assert row.slug == "amadp+guard-attention-off-at-inverse_model-learned-covert_guidance-0"
    assert Row.parse(row) is row and pickle.loads(pickle.dumps(row)) == row


def test_every_presets_row_round_trips_to_its_text():
    """Stage keys and folder names are the rows' text: parsing must give it back unchanged."""
    for name in PRESETS:
        plan = make_plan(name, seeds=1)
        for row in (*plan.algorithms, *plan.references):
            assert str(Row.parse(str(row))) == str(row)
        for text in (*PRESETS[name].get("algorithms", []), *PRESETS[name].get("ablations", [])):
            assert str(Row.parse(text)) == text


@pytest.mark.parametrize("text, match", [
    ("", "a row must be a name"),
    ("+guard", "expected LEARNER"),
    ("amadp:attention", "must look like key=value"),
    ("amadp@", "no sampling option after '@'"),
])
def test_malformed_rows_are_one_line_errors(text, match):
    with pytest.raises(ConfigError, match=match):
        Row.parse(text)


@pytest.mark.parametrize("text, match", [
    ("amadpp", "unknown algorithm 'amadpp'"),
    ("amadp:attentoin=off", r"has no option\(s\) \['attentoin'\]"),
    ("bc@sampling_steps=5", "bc has no sampling options"),
    ("amadp@horizon=32", "not sampling option"),
])
def test_the_registry_checks_a_rows_learner_and_options(text, match):
    with pytest.raises(ConfigError, match=match):
        check_row(Row.parse(text))


def test_the_registry_knows_whether_a_learner_plans_without_importing_it():
    assert ALGORITHMS == tuple(REGISTRY)
    for name in ALGORITHMS:
        spec = learner(name)
        assert spec.name == name and spec.plans == plans(name)
        assert spec.make_config("quick").train_steps > 0
