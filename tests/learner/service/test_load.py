"""Load at the door: 32 scene streams on loopback push as fast as they can for a few
seconds, one message in ten invalid, while the learner trains (``benchmarks/
load_streams.py``, the same code), the streams following credits. The buffer stays within
its bound, every message is counted once, every invalid one under the reason it was made
for, no valid one is refused as overflow, at most 5 % of the valid env steps are thrown
away (stale), and the learner's memory does not keep growing. No timing is asserted."""

import pytest

from benchmarks import load_streams
from tests.support.helpers import counts_add_up

pytestmark = pytest.mark.slow

RSS_MARGIN_MIB = 32  # the second half's peak may exceed the first half's by this much


def test_32_streams_keep_the_learner_bounded_and_every_reject_counted(tmp_path):
    r = load_streams.run(streams=32, seconds=8.0, invalid=0.1, procs=2, run_dir=tmp_path)
    learner, streams, rss = r["learner"], r["streams"], r["rss_mib"]

    # no call failed but the invalid ones, each with its status and reason
    assert streams["errors"] == {}
    assert set(streams["invalid_sent"]) == set(load_streams.INVALID_KINDS)
    assert learner["rejected_by_reason"] == streams["invalid_sent"] == streams["refused"]

    # every message sent arrived and ended as exactly one outcome; no valid one was rejected
    invalid = sum(streams["invalid_sent"].values())
    assert learner["episodes_received"] == streams["valid_sent"] + invalid
    assert learner["episodes_rejected"] == invalid
    assert counts_add_up(learner)
    assert learner["episodes_duplicate"] == 0

    # credits: every valid episode was promised, none refused; few stale
    assert learner["episodes_overflow"] == 0 and streams["reply_overflow"] == 0
    assert learner["credits"]["episodes_unpromised"] == 0
    assert streams["credit_waits"] > 0  # the learner was the bottleneck: streams waited
    assert r["waste"]["wasted_fraction"] <= 0.05, r["waste"]

    # backpressure, not a growing queue: the buffer never held more than its bound
    # (it takes episodes while below it, so the last one may pass it by its length - 1)
    bound = learner["buffer_limit_steps"] + load_streams.MAX_EPISODE_STEPS - 1
    assert 0 < learner["buffer_peak_steps"] <= bound
    assert r["buffer_steps_sampled_max"] <= bound
    assert learner["version"] >= 2  # the learner trained under the load

    # memory: flat after the first half
    assert rss["second_half_peak"] < rss["first_half_peak"] + RSS_MARGIN_MIB, rss
    assert len(r["samples"]) >= 4
