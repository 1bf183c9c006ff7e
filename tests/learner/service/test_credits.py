"""The credit ledger (``learner.service.credits``), pure: how many episode slots it grants,
to whom, and when it grants again."""

from learner.service.credits import CreditLedger

CAPACITY, ROUND = 1280, 1024  # the buffer's bound and a round, env steps


def _ledger(*workers: str, first_reserve: int = 8) -> CreditLedger:
    ledger = CreditLedger(first_reserve=first_reserve)
    for w in workers:
        ledger.join(w, 0)
    return ledger


def _room_holds(ledger: CreditLedger, buffered: int) -> bool:
    return buffered + ledger.reserved_steps() <= ledger.room(0, CAPACITY, ROUND)


def test_grants_fill_the_room_and_never_exceed_it():
    ledger = _ledger(*(f"w{i}" for i in range(32)))
    changed = ledger.grant(0, CAPACITY, ROUND, now=0.0)
    # 1280 steps of 8 per slot: 160 slots, 5 for each of the 32 streams
    assert ledger.outstanding() == 160 and ledger.reserved_steps() == CAPACITY
    assert changed == {f"w{i}": 5 for i in range(32)}
    assert ledger.grant(0, CAPACITY, ROUND, now=0.0) == {}  # nothing more to give
    # with 1000 steps buffered, a fresh ledger gives only what is left: 35 slots
    other = _ledger("a", "b", "c")
    other.grant(1000, CAPACITY, ROUND, now=0.0)
    assert other.outstanding() == 35 and _room_holds(other, 1000)
    assert sorted(other.until(w) for w in "abc") == [11, 12, 12]  # evened out


def test_an_arrival_uses_a_slot_and_frees_only_what_the_reservation_overestimated():
    ledger = _ledger("a", "b")
    ledger.grant(0, CAPACITY, ROUND, now=0.0)
    assert ledger.until("a") == 80 and ledger.until("b") == 80
    # a's episodes 0..79 arrive, 8 steps each: the buffer holds what the slots reserved
    buffered = 0
    for i in range(80):
        assert ledger.arrive("a", i, 8)
        buffered += 8
        assert ledger.grant(buffered, CAPACITY, ROUND, now=1.0) == {}
        assert _room_holds(ledger, buffered)
    assert ledger.worker_view("a", now=1.0)["credit"] == 0  # a waits: no slot left
    assert ledger.stats(now=1.0)["waiting"] == 1
    # a 4-step episode of b leaves 4 steps unused: not a slot (8) yet; a second one is
    assert ledger.arrive("b", 0, 4) and ledger.grant(buffered + 4, CAPACITY, ROUND, 1.0) == {}
    assert ledger.arrive("b", 1, 4)
    assert ledger.grant(buffered + 8, CAPACITY, ROUND, now=1.5) == {"a": 81}  # the neediest


def test_a_taken_round_grants_the_room_again_and_waits_are_counted():
    ledger = _ledger("a", "b")
    ledger.grant(0, CAPACITY, ROUND, now=0.0)
    for w in "ab":
        for i in range(80):
            ledger.arrive(w, i, 8)
    assert ledger.grant(CAPACITY, CAPACITY, ROUND, now=10.0) == {}
    assert ledger.stats(now=12.0)["waiting"] == 2
    # the round is taken: the buffer is empty, 160 slots again, 80 each
    assert ledger.grant(0, CAPACITY, ROUND, now=12.0) == {"a": 160, "b": 160}
    view = ledger.worker_view("a", now=20.0)
    assert view == {"credit": 80, "credit_waits": 1, "credit_wait_seconds": 2.0}
    stats = ledger.stats(now=20.0)
    assert stats["waits"] == 2 and stats["wait_seconds"] == 4.0
    assert stats["granted"] == 320 and stats["episodes_promised"] == 160


def test_a_stream_that_leaves_frees_its_credit_for_the_others():
    ledger = _ledger("a", "b")
    ticket_c = ledger.join("c", 0)
    ledger.grant(0, CAPACITY, ROUND, now=0.0)
    assert ledger.outstanding() == 160
    assert ledger.leave("c", ticket_c, now=1.0)
    assert not ledger.leave("c", ticket_c, now=1.0)  # once
    assert ledger.until("c") is None and ledger.outstanding() < 160
    changed = ledger.grant(0, CAPACITY, ROUND, now=1.0)
    assert ledger.outstanding() == 160 and set(changed) == {"a", "b"}
    assert ledger.until("a") + ledger.until("b") == 160


def test_a_newer_stream_of_a_worker_keeps_its_promise_and_the_older_one_leaves_nothing():
    ledger = _ledger("a")
    old = ledger.join("b", 0)
    ledger.grant(0, CAPACITY, ROUND, now=0.0)
    assert ledger.until("b") == 80
    new = ledger.join("b", 3)  # the worker reconnected; 3 of its episodes had arrived
    assert ledger.until("b") == 80  # its episodes in play stay promised
    assert not ledger.leave("b", old, now=1.0)  # the old call's late end changes nothing
    assert ledger.until("b") == 80 and ledger.leave("b", new, now=1.0)


def test_episodes_past_the_promise_or_of_no_stream_are_unpromised():
    ledger = _ledger("a")
    ledger.grant(1270, CAPACITY, ROUND, now=0.0)  # room for one slot
    assert ledger.until("a") == 1
    assert ledger.arrive("a", 0, 8)
    assert not ledger.arrive("a", 1, 8)  # it played past its credit
    assert not ledger.arrive("stranger", 0, 8)  # no credit stream: the old client
    assert not ledger.arrive("a", -1, 8)  # no index: cannot be matched
    stats = ledger.stats(now=0.0)
    assert (stats["episodes_promised"], stats["episodes_unpromised"]) == (1, 3)
    # credit resumes past the episodes it played on its own
    ledger.grant(0, CAPACITY, ROUND, now=0.0)
    assert ledger.until("a") == 2 + 160


def test_the_reserve_follows_the_longest_recent_episode():
    ledger = _ledger("a", first_reserve=64)
    ledger.grant(0, CAPACITY, ROUND, now=0.0)
    assert ledger.reserve == 64 and ledger.outstanding() == 20
    ledger.arrive("a", 0, 8)
    ledger.arrive("a", 1, 30)
    assert ledger.reserve == 30
    # 18 outstanding, 38 steps buffered: (1280 - 38) // 30 = 41 slots of 30 in all
    ledger.grant(38, CAPACITY, ROUND, now=0.0)
    assert ledger.outstanding() == (CAPACITY - 38) // 30
    assert _room_holds(ledger, 38)


def test_a_round_can_always_fill_even_when_the_bound_is_tight():
    # bound 1100, round 1024, episodes of 100: 1024 + 100 > 1100, so the ledger promises
    # up to a round and a slot; with 1000 buffered one more slot is still granted
    ledger = _ledger("a", first_reserve=100)
    assert ledger.room(1000, 1100, ROUND) == 124
    ledger.grant(1000, 1100, ROUND, now=0.0)
    assert ledger.outstanding() == 1


def test_an_episode_refused_at_the_door_uses_up_its_slot():
    ledger = _ledger("a")
    ledger.grant(1270, CAPACITY, ROUND, now=0.0)
    assert ledger.until("a") == 1 and ledger.outstanding() == 1
    ledger.skip("a", 0)  # episode 0 was rejected: no reservation waits for it
    assert ledger.outstanding() == 0
    assert ledger.grant(1270, CAPACITY, ROUND, now=0.0) == {"a": 2}


def test_fewer_slots_than_streams_go_round_so_no_stream_starves():
    """Three slots a round for four streams, each episode 100 steps: every stream plays
    its three quarters of the rounds (a tie broken by the streams' order gave the last
    stream none), and one that joins late, as a worker's new process does, gets its share
    from then on."""
    ledger = CreditLedger(first_reserve=100)
    for w in "abcd":
        ledger.join(w, 0)
    played = dict.fromkeys("abcde", 0)

    def rounds(n: int, now: float) -> None:
        for r in range(n):
            ledger.grant(0, 300, 200, now=now + r)  # an empty buffer: 300 steps, 3 slots
            for w, s in ledger.streams.items():
                while s.outstanding:
                    assert ledger.arrive(w, s.next_index, 100)
                    played[w] += 1
            # the round of 300 steps is taken: the buffer is empty again

    rounds(400, now=0.0)
    assert sum(played.values()) == 1200
    assert all(played[w] == 300 for w in "abcd"), played
    ledger.join("e", 0)
    before = dict(played)
    rounds(500, now=1000.0)
    gained = {w: played[w] - before[w] for w in "abcde"}
    assert all(gained[w] == 300 for w in "abcde"), gained
