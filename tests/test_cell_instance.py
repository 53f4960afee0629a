"""Instance identities and the holder verdicts (cell/instance.py), and how ``tracecell watch``
shows the holder: generated identities and sets of daemons, checked against the rule
"a serving daemon keeps the cell; else the earliest announced (then smallest id) wins"."""

from __future__ import annotations

import string

import zenoh
from hypothesis import given, settings, strategies as st

from cell.cmd_watch import Dashboard
from cell.instance import Instance, blocking_holder, displacing_holder, key_chunk
from cell.keys import CellKeys

KEYS = CellKeys("tracecell/cell1")

instances = st.builds(
    Instance,
    id=st.text(alphabet="0123456789abcdef", min_size=32, max_size=32),
    host=st.text(min_size=0, max_size=40).map(key_chunk),
    pid=st.integers(min_value=1, max_value=2**22),
    started_at=st.floats(min_value=1e9, max_value=4e9).map(lambda t: round(t, 6)),
)
groups = st.lists(instances, min_size=1, max_size=8, unique_by=lambda i: i.id)


@given(instances)
def test_the_identity_survives_its_token_key(instance: Instance) -> None:
    for key in (KEYS.alive_of(instance.chunks), KEYS.claim_of(instance.chunks)):
        zenoh.KeyExpr(key)  # a valid key expression, whatever the host name was
        identity = KEYS.identity_of(key)
        assert identity is not None and Instance.from_chunks(identity) == instance
    assert Instance.from_doc(instance.doc()) == instance


@given(st.text(max_size=60))
def test_any_text_becomes_one_key_chunk(text: str) -> None:
    chunk = key_chunk(text)
    assert chunk and set(chunk) <= set(string.ascii_letters + string.digits + "._-")
    assert str(zenoh.KeyExpr(f"a/{chunk}/b")) == f"a/{chunk}/b"


def test_keys_that_do_not_name_an_instance_are_ignored() -> None:
    assert KEYS.identity_of(KEYS.alive) is None and KEYS.identity_of(KEYS.status) is None
    assert CellKeys("a/5/7/1e9").identity_of("a/5/7/1e9/alive") is None  # a plain token, whatever the root
    for identity in ("host/notapid/1.0/abc", "host/1/2.0", "host/1/2.0/abc/extra", "host/1/soon/abc"):
        assert Instance.from_chunks(identity) is None, identity


@settings(max_examples=300)
@given(groups)
def test_of_daemons_starting_together_exactly_the_earliest_serves(starting: list[Instance]) -> None:
    winners = [i for i in starting if blocking_holder(i, [], starting) is None]
    assert winners == [min(starting, key=lambda i: (i.started_at, i.id))]


@settings(max_examples=300)
@given(groups, groups)
def test_no_starting_daemon_serves_while_another_serves(serving: list[Instance], starting: list[Instance]) -> None:
    serving_ids = {i.id for i in serving}
    for i in starting:
        if i.id not in serving_ids:
            blocker = blocking_holder(i, serving, starting)
            assert blocker is not None and blocker.id in serving_ids  # even one announced later


@settings(max_examples=300)
@given(groups)
def test_of_daemons_that_served_apart_exactly_the_earliest_keeps_serving(serving: list[Instance]) -> None:
    keep = [i for i in serving if displacing_holder(i, serving) is None]
    assert keep == [min(serving, key=lambda i: (i.started_at, i.id))]
    for i in serving:
        if i not in keep:
            assert displacing_holder(i, serving) == keep[0]


def _beat(instance: Instance | None, seq: int) -> dict:
    doc = {"cell": "cell1", "seq": seq, "daemon": "running", "period_s": 1.0, "robot": {"state": "ready"}}
    return {**doc, "instance": instance.doc()} if instance is not None else doc


def test_watch_shows_the_holder_and_notes_a_change_of_holder() -> None:
    first = Instance("a" * 32, "cellpc", 4242, 1765561234.5)
    second = Instance("b" * 32, "standby", 777, 1765561300.25)
    board = Dashboard()
    board.on_heartbeat(KEYS.status, _beat(first, 1))
    board.on_status(KEYS.job_status("j"), {"id": "j", "state": "queued", "instance": first.doc()})
    screen = board.render()
    assert f"held by {first.describe()}" in screen and "holder changed" not in screen
    board.on_heartbeat(KEYS.status, _beat(second, 1))
    screen = board.render()
    assert f"held by {second.describe()}" in screen
    assert f"before, {first.describe()}" in screen and "holder changed at " in screen
    older = Dashboard()
    older.on_heartbeat(KEYS.status, _beat(None, 1))
    assert "held by a daemon without identity" in older.render()
