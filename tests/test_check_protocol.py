"""Check protocols: the named ones, legs written as F/B counts, and bad specs."""

import pytest

from distoxcal.check_protocol import DEFAULT_PROTOCOL, PROTOCOLS, CheckStep, protocol
from distoxcal.errors import OptionError


def test_default_is_one_leg_forward_and_back_at_four_rolls():
    p = protocol()
    assert p.name == DEFAULT_PROTOCOL == "fore-back"
    assert len(p.steps) == 8 and p.legs == ("1",) and p.has_back
    assert [s.back for s in p.steps] == [False] * 4 + [True] * 4
    assert [s.roll_deg for s in p.steps] == [0, 90, 180, 270] * 2
    assert p.steps[0].words == "leg 1 forward, display up"
    assert p.steps[5].words == "leg 1 back, roll a quarter turn"


def test_four_faces_is_sexytopos_display_up_right_down_left():
    p = protocol("four-faces")
    assert [s.words for s in p.steps] == [
        "leg 1 forward, display up", "leg 1 forward, display right",
        "leg 1 forward, display down", "leg 1 forward, display left"]
    assert not p.has_back


def test_legs_spec_gives_each_leg_its_shots():
    p = protocol("F4B4,F4B1")
    assert p.legs == ("1", "2") and len(p.steps) == 13
    assert p.steps[-1] == CheckStep("2", True, None, "leg 2 back")
    assert protocol("f4") == protocol("F4") and len(protocol("F4").steps) == 4
    assert protocol("B2").steps[1].roll_deg == 180 and not protocol("B2").has_back
    assert protocol("F3").steps[1].words == "leg 1 forward, roll a third of a turn"
    assert protocol(" Fore-Back ") is PROTOCOLS["fore-back"]


@pytest.mark.parametrize("spec", ["", "X4", "F0", "F4B", "B4F4", "F4,,B4", "F99", "F4;B4",
                                  ",".join(["F1"] * 11), 4])
def test_bad_spec_names_the_option_and_value(spec):
    with pytest.raises(OptionError) as e:
        protocol(spec)
    assert e.value.option == "protocol" and e.value.value == spec
    assert "F4B4" in e.value.expected


def test_round_trips_as_dict():
    d = protocol("F2B2").to_dict()
    assert d["name"] == "F2B2" and len(d["steps"]) == 4
    assert d["steps"][2] == {"leg": "1", "back": True, "roll_deg": 0.0,
                             "words": "leg 1 back, display up"}
