"""Recording protocols: built-ins expand to the paper's session, bad files name the field."""

import pytest
import yaml

from pipeline.errors import UserError
from pipeline.protocol import builtin_protocols, expand, load_protocol


def test_builtins_exist():
    assert {"full", "calibration", "gestures", "composed"} <= set(builtin_protocols())


def test_full_protocol_has_60_repetitions_of_12_gestures_and_10_composed():
    p = load_protocol("full")
    gestures = [s for s in p.steps if s.kind in ("sg", "dg")]
    assert len(gestures) == 60 * 12
    for label in [f"SG{i}" for i in range(1, 9)] + [f"DG{i}" for i in range(1, 5)]:
        assert sum(s.label == label for s in gestures) == 60
    assert sum(s.kind == "composed" for s in p.steps) == 10
    assert all(len(s.parts) == 2 for s in p.steps if s.kind == "composed")
    static = [s for s in p.steps if s.kind == "calibration-static"]
    motion = [s for s in p.steps if s.kind == "calibration-motion"]
    assert len(static) == len(motion) == 1 and static[0].duration_s == motion[0].duration_s
    assert [s.index for s in p.steps] == list(range(len(p.steps)))


def test_each_round_performs_every_gesture_once_in_a_seeded_order():
    p = load_protocol("gestures")
    gestures = [s for s in p.steps if s.kind in ("sg", "dg")]
    first = [s.label for s in gestures if s.repetition == 1]
    second = [s.label for s in gestures if s.repetition == 2]
    assert sorted(first) == sorted(second) and first != second
    assert [s.label for s in load_protocol("gestures").steps] == [s.label for s in p.steps]


@pytest.mark.parametrize("data, field", [
    ({"name": "x"}, "sections"),
    ({"name": "x", "sections": [{"gestures": {"labels": ["XX"]}}]}, "sections[0].gestures.labels"),
    ({"name": "x", "sections": [{"gestures": {"labels": ["SG1"], "repetitions": 0}}]}, "sections[0].gestures.repetitions"),
    ({"name": "x", "sections": [{"calibration": {"static_s": -1}}]}, "sections[0].calibration.static_s"),
    ({"name": "x", "sections": [{"composed": {"sequences": [["SG1", "DG1"]]}}]}, "sections[0].composed.sequences"),
    ({"name": "x", "sections": [{"dance": {}}]}, "sections[0].dance"),
    ({"name": "x", "sections": [{"gestures": {"labels": ["SG1"], "repetition": 5}}]}, "sections[0].gestures.repetition"),
    ({"name": "x", "sections": [{"walk": {"seconds": 3, "second": 4}}]}, "sections[0].walk.second"),
    ({"name": "x", "seeds": 3, "sections": [{"walk": {}}]}, "seeds"),
])
def test_bad_protocols_name_the_field(data, field):
    with pytest.raises(UserError, match=f"'{field.replace('[', '.').replace(']', '.')}"):
        expand(data, "p.yaml")


def test_protocol_from_a_yaml_file(tmp_path):
    path = tmp_path / "short.yaml"
    path.write_text(yaml.safe_dump({"name": "short", "sections": [{"gestures": {"labels": ["SG1", "DG2"], "repetitions": 2}}]}))
    p = load_protocol(path)
    assert p.name == "short" and [s.kind for s in p.steps].count("sg") == 2
    with pytest.raises(UserError, match="not found"):
        load_protocol(tmp_path / "missing.yaml")
    with pytest.raises(UserError, match="unknown protocol"):
        load_protocol("nonesuch")


@pytest.mark.parametrize("section, typo, meant", [("gestures", "repetition", "repetitions"), ("calibration", "static", "static_s"),
                                                  ("work", "activity", "activities"), ("composed", "sequence", "sequences")])
def test_a_mistyped_field_is_refused_with_the_field_meant(section, typo, meant):
    """A typo used to be ignored: ``repetition: 5`` recorded the default 60 repetitions."""
    with pytest.raises(UserError, match=f"unknown; did you mean {meant}\\?"):
        expand({"name": "x", "sections": [{section: {typo: 1}}]}, "p.yaml")
