"""Answer extraction: formatting variants are tolerated, anything without a clean delimited list is rejected."""

import pytest

from codrive_cli.vlm.answer import AnswerError, parse_groups, parse_pairs

GOOD = [
    ("####[[1, 5], [2, 7]]", [[1, 5], [2, 7]]),
    ("Step 1 ... step 4.\n#### [[1,5]]", [[1, 5]]),
    ("```\n####[[1, 5]]\n```", [[1, 5]]),
    ("**####[[V1, R5]]**", [[1, 5]]),
    ("####[(1, 5), (2, 7)].", [[1, 5], [2, 7]]),
    ("####\n[[1, 5]]\nThat is my answer.", [[1, 5]]),
    ("#### ```json\n[[\"V1\", \"R5\"]]\n```", [[1, 5]]),
    ("####[[vehicle 1, request 5]]", [[1, 5]]),
    ("####[1, 5]", [[1, 5]]),
    ("####[]", []),
    ("The format is ####[[v, r], ...]. Final answer:\n####[[2, 7]]", [[2, 7]]),
    ("####[[2, 7]]\nReminder of the format: ####[[vehicle_id, request_id], ...]", [[2, 7]]),
]


@pytest.mark.parametrize("reply, pairs", GOOD)
def test_formatting_variants_parse_to_the_same_pairs(reply, pairs):
    assert parse_pairs(reply) == pairs


BAD = [
    ("", "empty"),
    ("   \n ", "empty"),
    ("Vehicle 1 should pick up request 5.", "delimiter"),
    ('I propose {"assignments": [[1, 5]]} as JSON.', "delimiter"),
    ("[[1, 5], [2, 7]]", "delimiter"),
    ("####", "no list"),
    ("#### none", "no list"),
    ('#### {"pairs": [[1, 5]]}', "no list"),
    ("####[[1, 5]", "unbalanced"),
    ("####[[1.5, 5]]", "integer"),
    ("####[[1, 5, 7]]", "pair"),
    ("####[[true, 5]]", "integer"),
    ("####[[a, b]]", "integer"),
    ("####[[1,, 5]]", "syntax"),
    ("#" * 1_000_000, "no list"),
    ("####" + "[" * 200_000 + "]" * 200_000, "nested"),
    ("####[[[1], 5]]", "integer"),
]


@pytest.mark.parametrize("reply, why", BAD, ids=[b[1] + str(i) for i, b in enumerate(BAD)])
def test_unusable_replies_raise_with_a_reason(reply, why):
    with pytest.raises(AnswerError, match=why):
        parse_pairs(reply)


def test_a_megabyte_of_prose_before_the_answer_is_fine():
    assert parse_pairs("x" * 1_000_000 + "\n####[[2, 7]]") == [[2, 7]]


def test_grouping_answers():
    assert parse_groups("####[[0, 3], [2, 5, 7]]") == [[0, 3], [2, 5, 7]]
    assert parse_groups("close pair\n####[0, 3]") == [[0, 3]]
    assert parse_groups("####[]") == []
    with pytest.raises(AnswerError):
        parse_groups("####[[0, 'x']]")
