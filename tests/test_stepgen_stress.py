"""``benchmarks/stepgen_stress.py`` at a small N: its JSON adds up, and its draws are legal.

Two sequences of two actions, under the shipped gains and under ``start_blend=0`` side by side
(one batch of 4, one compiled program), through the script's own ``main`` in this process; then
the same through its ``run``, for the per-sequence arrays the JSON sums up (the second compile
is a hit in the persistent cache).
"""

from __future__ import annotations

import dataclasses
import json

import pytest

from mjxwalk import config as config_lib
from mjxwalk import macro
from mjxwalk.env.step_level import StepLevelEnv

SEQUENCES, LENGTH = 2, 2


@pytest.fixture(scope="module")
def stress(tmp_path_factory):
    from benchmarks import stepgen_stress

    out = tmp_path_factory.mktemp("stress") / "stress.json"
    argv = ["--sequences", str(SEQUENCES), "--length", str(LENGTH), "--json", str(out)]
    argv += ["--variant", "base", "--variant", "start_blend=0"]
    assert stepgen_stress.main(argv) == 0
    cfg = config_lib.load(stepgen_stress.DEFAULT_CONFIG)
    env = StepLevelEnv(cfg)
    gains = [env.gains, dataclasses.replace(env.gains, start_blend=0.0)]
    arrays = stepgen_stress.run(
        cfg, list(range(SEQUENCES)), LENGTH, 0, gains, log=lambda *a, **k: None, env=env
    )
    summaries = [stepgen_stress.summarise(a, list(range(SEQUENCES))) for a in arrays]
    return json.loads(out.read_text()), arrays, summaries


def test_the_json_names_both_variants_and_their_gains(stress):
    stress = stress[0]
    base, old = stress["variants"]
    assert (base["variant"], old["variant"]) == ("base", "start_blend=0")
    assert base["gains"]["start_blend"] == pytest.approx(0.3)
    assert old["gains"]["start_blend"] == 0.0
    # the rest of the gains are the shipped ones in both
    assert {k: v for k, v in old["gains"].items() if k != "start_blend"} == {
        k: v for k, v in base["gains"].items() if k != "start_blend"
    }
    assert stress["positions_done"] == LENGTH


def test_the_json_is_the_summary_of_the_arrays(stress):
    data, _, summaries = stress
    for variant, summary in zip(data["variants"], summaries, strict=True):
        assert {k: variant[k] for k in summary} == summary


def test_the_counts_add_up(stress):
    for v in stress[0]["variants"]:
        assert v["sequences"] == SEQUENCES and v["length"] == LENGTH
        by_action = v["by_action"].values()
        assert sum(r["actions"] for r in by_action) == v["actions"]
        assert sum(r["falls"] for r in by_action) == v["falls"] == len(v["fall_list"])
        assert sum(r["actions"] for r in v["by_position"]) == v["actions"]
        assert v["by_position"][0]["actions"] == SEQUENCES  # every sequence starts
        # a sequence that falls stops there: what ran is everything but what came after falls
        after = sum(LENGTH - 1 - f["position"] for f in v["fall_list"])
        assert v["actions"] == SEQUENCES * LENGTH - after
        assert v["falls_mid_action"] >= v["falls"]  # falling at the end is falling during it
        assert v["sequences_up"] == SEQUENCES - len({f["sequence"] for f in v["fall_list"]})


def test_both_variants_draw_the_same_legal_sequences(stress):
    """The draws depend on the sequence's key alone, so the variants run the same actions while
    both are up, and no action is the safeguard's "dangerous" one after the one before."""
    _, (base, old), _ = stress
    both = base["alive"] & old["alive"]
    assert both[0].all()
    assert (base["action"][both] == old["action"][both]).all()
    for out in (base, old):
        actions = out["action"]
        assert ((actions >= 0) & (actions < macro.NUM_ACTIONS)).all()
        for s in range(SEQUENCES):
            for p in range(1, LENGTH):
                if out["alive"][p, s]:
                    assert not bool(macro.dangerous(actions[p - 1, s], actions[p, s])), actions
