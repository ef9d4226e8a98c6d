"""The usability study's instruments (`assessment.questionnaires`): SUS and Raw TLX scored as their
authors define them (hand-computed sheets), the answer sheets' checks, and the class summary."""

from __future__ import annotations

import pytest

from roboscope_gym.assessment.questionnaires import (
    SUS,
    TLX,
    QuestionnaireError,
    parse_names,
    raw_tlx,
    response,
    summary,
    sus_band,
    sus_score,
)


def _sus(*answers):
    return {str(k): v for k, v in enumerate(answers, start=1)}


@pytest.mark.parametrize("answers, expected", [
    ((3,) * 10, 50.0),  # all neutral: every item contributes 2
    ((5, 1) * 5, 100.0),  # agree with the positive (odd) items, disagree with the negative (even) ones
    ((1, 5) * 5, 0.0),
    ((5,) * 10, 50.0),  # agreeing with everything: odd 4 x 5, even 0 x 5
    # by hand: odd (4-1)+(4-1)+(5-1)+(3-1)+(4-1) = 15; even (5-2)+(5-1)+(5-2)+(5-3)+(5-1) = 16; 2.5 x 31
    ((4, 2, 4, 1, 5, 2, 3, 3, 4, 1), 77.5),
])
def test_sus_is_brookes_score(answers, expected):
    assert sus_score(_sus(*answers)) == expected
    assert SUS.score(_sus(*answers)) == {"sus": expected}


def test_the_sus_items_are_brookes_ten_statements_in_order():
    assert len(SUS.items) == 10
    assert SUS.items[0].text == "I think that I would like to use this system frequently."
    assert SUS.items[9].text == "I needed to learn a lot of things before I could get going with this system."
    assert [i.values for i in SUS.items] == [[1, 2, 3, 4, 5]] * 10


def test_raw_tlx_is_the_unweighted_mean_of_the_six_subscales():
    sheet = {"mental": 70, "physical": 20, "temporal": 55, "performance": 30, "effort": 65, "frustration": 40}
    s = TLX.score(sheet)
    assert s["raw_tlx"] == pytest.approx((70 + 20 + 55 + 30 + 65 + 40) / 6)  # 46.67
    assert s["subscales"] == sheet
    assert raw_tlx(dict.fromkeys(sheet, 100)) == 100.0
    perf = next(i for i in TLX.items if i.id == "performance")
    assert (perf.low_label, perf.high_label) == ("perfect", "failure")
    assert len(perf.values) == 21


@pytest.mark.parametrize("instrument, sheet, words", [
    (SUS, {**_sus(*(3,) * 9)}, ["item 10", "not answered", "1 (strongly disagree) to 5"]),
    (SUS, {**_sus(*(3,) * 10), "4": 6}, ["item 4", "not on the scale", "1 (strongly disagree) to 5"]),
    (SUS, {**_sus(*(3,) * 10), "2": 2.5}, ["item 2", "not on the scale"]),
    (SUS, {**_sus(*(3,) * 10), "1": "yes"}, ["item 1", "not a number"]),
    (SUS, {**_sus(*(3,) * 10), "1": True}, ["item 1", "not an answer"]),
    (SUS, {**_sus(*(3,) * 10), "11": 3}, ["unknown item", "11"]),
    (TLX, {"mental": 50, "physical": 50, "temporal": 52, "performance": 50, "effort": 50, "frustration": 50},
     ["item temporal", "steps of 5"]),
    (TLX, {"mental": 50, "physical": 50, "temporal": 50, "performance": 105, "effort": 50, "frustration": 50},
     ["item performance", "0 (perfect) to 100 (failure)"]),
    (TLX, {"mental": 50, "physical": 50, "temporal": 50, "performance": 50, "effort": 50},
     ["item frustration", "not answered"]),
])
def test_a_bad_sheet_names_the_item_and_what_it_allows(instrument, sheet, words):
    with pytest.raises(QuestionnaireError) as e:
        instrument.check(sheet)
    for w in words:
        assert w in str(e.value)


def test_bands_names_and_records():
    assert sus_band(50.0) == "OK" and sus_band(68.0) == "good" and sus_band(90.0) == "best imaginable"
    assert sus_band(30.0) == "poor" and sus_band(0.0) == "worst imaginable"
    assert parse_names("sus, TLX,sus") == ("sus", "tlx") and parse_names(None) == ()
    with pytest.raises(QuestionnaireError, match="unknown questionnaire 'nasa'"):
        parse_names("sus,nasa")
    skipped = response("tlx", None, trainee="ana", episodes=[0, 1], mode="onsite")
    assert skipped["status"] == "skipped" and skipped["answers"] is None and skipped["score"] is None
    with pytest.raises(QuestionnaireError, match="item 3"):
        response("sus", {"1": 3, "2": 3}, trainee="ana", episodes=[0], mode="onsite")


def test_the_class_summary_counts_each_trainees_latest_answer_and_leaves_skips_out():
    def sus(who, value, at):
        return {**response("sus", _sus(*(value,) * 10), trainee=who, episodes=[0], mode="onsite"), "answered_at": at}
    good = _sus(5, 1, 5, 1, 5, 1, 5, 1, 5, 1)  # 100
    recs = [sus("ana", 3, "2026-01-01T10:00:00"),  # 50, then 100 later: the latest counts
            {**response("sus", good, trainee="ana", episodes=[1], mode="onsite"), "answered_at": "2026-01-02T10:00:00"},
            sus("ben", 3, "2026-01-01T11:00:00"),  # 50
            {**response("sus", _sus(4, 2, 4, 2, 4, 2, 4, 2, 4, 2), trainee="cy", episodes=[0], mode="remote"),
             "answered_at": "2026-01-01T12:00:00"},  # 75
            response("sus", None, trainee="dan", episodes=[0], mode="onsite"),
            response("tlx", dict.fromkeys([i.id for i in TLX.items], 40), trainee="ben", episodes=[0], mode="onsite")]
    s = summary(recs)
    assert s["sus"]["n"] == 3 and s["sus"]["mean"] == pytest.approx(75.0) and s["sus"]["median"] == 75.0
    assert s["sus"]["band"] == "good" and s["skipped"] == 1
    assert s["trainees"]["ana"]["sus"]["sus"] == 100.0
    assert s["tlx"]["n"] == 1 and s["tlx"]["raw_tlx_mean"] == 40.0 and s["tlx"]["subscales"]["effort"] == 40.0
    assert summary([])["sus"] is None
