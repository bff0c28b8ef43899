"""The experiment report's judgement: each run against its task set's B, and the paper's claims."""

from __future__ import annotations

from agvsim.rl.experiment import ExperimentConfig, judge, target_share, verdict


def _run(method: str, final: float, greedy: float, converged: int | None, seed: int = 0, n: int = 5) -> dict:
    return {
        "config": {"grid": {"n_agvs": n}, "method": method, "world_seed": 0, "seed": seed},
        "summary": {"converged_episode": converged, "wall_s": 10.0},
        "rewards": [final] * 50,
        "greedy": {"reward": greedy, "tasks_done": 5.0, "obstacle_hits": 0.0},
        "tasks": 5,
    }


def test_a_run_meets_the_target_only_near_b_with_its_tasks_and_no_hits():
    cfg = ExperimentConfig()
    assert (target_share(cfg, 5), target_share(cfg, 10)) == (0.95, 0.90)
    best = {"score": 600.0, "actor": "pibt", "by_actor": {}}
    run = _run("lstm", 500, 575, 100)
    judge(cfg, run, best)
    assert run["target_met"] and abs(run["share_of_best"] - 575 / 600) < 1e-12
    for change in ({"reward": 560.0}, {"tasks_done": 4.0}, {"obstacle_hits": 1.0}):
        run = _run("lstm", 500, 575, 100)
        run["greedy"].update(change)
        judge(cfg, run, best)
        assert not run["target_met"], change


def test_claims_need_a_clear_margin_to_hold():
    level = [_run("lstm", 560, 589, 113, s) for s in range(3)] + [
        _run("mlp", 582, 565, 117, s) for s in range(3)
    ]
    text = verdict(level)
    assert "claim 1 (PPO-LSTM gets higher rewards): no clear difference" in text
    assert "claim 2 (PPO-LSTM converges in fewer steps): no clear difference" in text
    ahead = [_run("lstm", 600, 600, 80, s) for s in range(3)] + [
        _run("mlp", 500, 500, 120, s) for s in range(3)
    ]
    text = verdict(ahead)
    assert "rewards): holds" in text and "fewer steps): holds" in text
    never = [_run("lstm", 600, 600, None)] + [_run("mlp", 500, 500, 120)]
    assert "fewer steps): does not hold" in verdict(never)
