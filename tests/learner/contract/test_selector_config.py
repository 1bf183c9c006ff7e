"""The selector's options in ``TrainConfig``: the defaults are the selector as documented
(SPEC, "Effective trajectory selector"), and a bad value is refused with the field's name."""

import pytest

from learner.contract.config import ConfigError, SelectorConfig, TrainConfig


def test_the_defaults_are_the_documented_selector():
    cfg = SelectorConfig()
    assert (cfg.donors, cfg.max_donor_age) == ("all", 0)
    # V-trace's truncated weights for borrowed steps, IMPALA's bars (docs/results.md: the
    # default-budget study that chose it over the plain ratio against the donor)
    assert (cfg.borrowed_weight, cfg.rho_bar, cfg.c_bar) == ("vtrace", 1.0, 1.0)
    assert cfg.own_weight == 1.0  # every own step alike


@pytest.mark.parametrize(
    "selector, field",
    [
        ({"donors": "snapshots"}, "selector.donors"),
        ({"max_donor_age": -1}, "selector.max_donor_age"),
        ({"max_donor_age": 1.5}, "selector.max_donor_age"),
        ({"borrowed_weight": "retrace"}, "selector.borrowed_weight"),
        ({"rho_bar": 0}, "selector.rho_bar"),
        ({"c_bar": -1.0}, "selector.c_bar"),
        ({"own_weight": 0}, "selector.own_weight"),
        ({"own_weight": "twice"}, "selector.own_weight"),
        ({"own_weight_on": "return"}, "selector.own_weight_on"),
    ],
)
def test_bad_values_are_refused(selector, field):
    with pytest.raises(ConfigError, match=field):
        TrainConfig.from_dict({"selector": selector})


def test_good_values_are_taken():
    cfg = TrainConfig.from_dict({"selector": {"donors": "concurrent", "max_donor_age": 20}})
    assert (cfg.selector.donors, cfg.selector.max_donor_age) == ("concurrent", 20)
