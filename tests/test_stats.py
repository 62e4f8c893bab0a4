"""The bench's statistics and report on synthetic trials whose truth is known (no simulator)."""

import csv
import dataclasses
import math
import re

import numpy as np
import pytest

from app.evaluation.analysis import RC, compare, comparisons, human_pairs, pair_arms, seed_means
from app.evaluation.report import BenchReport, FailedTrial, Skipped, write_reports
from app.evaluation.results import TrialResult
from app.evaluation.stats import mean_ci, paired_difference, success_rate, time_to_criterion
from app.records import Stop, StopCode

REFERENCE = 0.33


def trial(
    policy,
    task,
    seed,
    rc_per_step,
    source="bench",
    stop=StopCode.STEP_LIMIT,
    pair=None,
    session=None,
    **labels,
):
    coverages = tuple(REFERENCE * rc for rc in rc_per_step)
    reached = next((k for k, rc in enumerate(rc_per_step) if rc > 0.99), None)
    return TrialResult(
        policy=policy,
        task=task,
        seed=seed,
        steps=len(coverages) - 1,
        reference_coverage=REFERENCE,
        initial_coverage=coverages[0],
        final_coverage=coverages[-1],
        relative_coverage=coverages[-1] / REFERENCE,
        normalized_improvement=(coverages[-1] - coverages[0]) / (REFERENCE - coverages[0]),
        reached_step=reached,
        stop=Stop(stop),
        source=source,
        pair_id=pair,
        pair_arm=None if pair is None else 1,
        session=session or f"/s/{source}-{policy}-{task}-{seed}",
        coverages=coverages,
        **labels,
    )


def test_a_true_difference_of_zero_is_covered_95_percent_of_the_time_and_p_is_uniform():
    rng = np.random.default_rng(7)
    covered, p_values = 0, []
    for _ in range(300):
        base = rng.uniform(0.7, 0.9, 20)
        result = paired_difference(base + rng.normal(0, 0.13, 20), base + rng.normal(0, 0.13, 20))
        covered += result.difference.ci.covers(0.0)
        p_values.append(result.p_value)
    assert 0.90 <= covered / 300 <= 0.98, covered
    assert 0.02 <= np.mean(np.array(p_values) < 0.05) <= 0.09  # the test's false-positive rate is its level


def test_a_clearly_positive_difference_is_found_and_its_interval_holds_the_truth():
    rng = np.random.default_rng(3)
    random_rc = rng.uniform(0.6, 0.9, 20)
    result = paired_difference(random_rc + 0.12 + rng.normal(0, 0.05, 20), random_rc)
    assert result.difference.ci.low > 0 and result.difference.ci.covers(0.12)
    assert result.p_value < 0.001 and result.wins >= 18 and result.n == 20


def test_identical_arms_are_all_ties_with_p_one():
    rc = [0.8, 0.9, 0.95, 0.7]
    result = paired_difference(rc, list(rc))
    assert (result.wins, result.ties, result.losses) == (0, 4, 0)
    assert result.p_value == 1.0 and result.difference.mean == 0 and result.difference.ci.covers(0)


def test_wilson_interval_stays_inside_zero_one_at_the_extremes():
    none, every = success_rate(0, 20), success_rate(20, 20)
    assert none.ci.low == 0 and 0.1 < none.ci.high < 0.2
    assert every.ci.high == pytest.approx(1) and 0.8 < every.ci.low < 0.9
    assert mean_ci([0.5]).ci.low != mean_ci([0.5]).ci.low  # NaN: one value has no interval


def test_steps_to_criterion_are_censored_at_the_last_step_taken():
    # reached at 2 and 3; never within 8 steps; refused (ended) at step 2 without reaching it
    ttc = time_to_criterion([2, 3, None, None], [2, 3, 8, 2], budget=8)
    assert (ttc.reached, ttc.censored) == (2, 2)
    # Kaplan–Meier: 1 of 4 at risk reach it at step 2; then 1 of the 2 still at risk at step 3
    assert ttc.reached_by[:4] == (0.0, 0.0, 0.25, pytest.approx(0.625))
    assert ttc.reached_by[8] == pytest.approx(0.625) and ttc.median == 3
    # counted as failures instead, the refused trial would make it 2/4 = 0.5 by step 3
    assert time_to_criterion([None, None, 5], [8, 8, 5], budget=8).median is None


def synthetic_bench():
    rng = np.random.default_rng(11)
    results = []
    for seed in range(10):
        for task, gain in (("easy", 0.15), ("hard", 0.0)):
            start = float(rng.uniform(0.6, 0.8))
            noise = float(rng.normal(0, 0.02))
            results.append(trial("random", task, seed, [start, start + 0.05 + noise]))
            mword = min(start + 0.05 + gain + float(rng.normal(0, 0.02)), 0.98)
            if task == "easy" and seed % 3 == 0:
                mword = 0.995  # meets the criterion
            results.append(
                trial(
                    "mword",
                    task,
                    seed,
                    [start, (start + mword) / 2, mword],
                    stop=StopCode.REFUSED if seed == 4 else StopCode.STEP_LIMIT,
                )
            )
    return results


def test_markdown_numbers_are_the_csvs_and_verdicts_follow_the_truth(tmp_path):
    results = synthetic_bench()
    report = BenchReport(
        ("mword", "random"),
        ("easy", "hard"),
        tuple(range(10)),
        8,
        0.99,
        "random",
        tuple(results),
        (FailedTrial("mword", "hard", 10, "RuntimeError: boom", "/s/x"),),
        (Skipped("/s/h", "0 steps: the human never acted"),),
    )
    write_reports(report, tmp_path)
    rows = list(csv.DictReader(open(tmp_path / "results.csv", encoding="utf-8")))
    assert len(rows) == 41 and [r["status"] for r in rows].count("failed") == 1
    ok = [r for r in rows if r["status"] == "ok"]
    table = (tmp_path / "results.md").read_text(encoding="utf-8")
    lines = {line.split(" |")[0]: line for line in table.splitlines() if line.startswith("| mword (n=")}
    mword_row = lines["| mword (n=10, 10)"].split(" | ")
    easy = [r for r in ok if r["policy"] == "mword" and r["task"] == "easy"]
    assert mword_row[2] == f"{np.mean([float(r['final_coverage']) for r in easy]):.4f}"
    assert mword_row[3].startswith(f"{np.mean([float(r['relative_coverage']) for r in easy]):.3f} [")
    successes = sum(r["reached_step"] != "" for r in easy)
    assert mword_row[4].startswith(f"{successes}/10 [") and successes == 4  # seeds 0, 3, 6, 9 reach 0.995
    assert mword_row[7] == "1"  # seed 4 was refused

    def rc(policy, task):
        return {
            r["seed"]: float(r["relative_coverage"]) for r in ok if (r["policy"], r["task"]) == (policy, task)
        }

    for task in ("easy", "hard"):
        a, b = rc("mword", task), rc("random", task)
        mean = np.mean([a[s] - b[s] for s in a])
        assert f"| {task} | rC (rC) | mword − random | 10 | {mean:+.3f} [" in table
    assert re.search(
        r"- mword beats random on easy in rC: \+0\.\d{3} rC \(mword − random\), 95 % CI \[0\.\d{3}, "
        r"0\.\d{3}\], better on 10/10",
        table,
    )
    assert "mword does not clearly beat random on hard in rC" in table
    assert "wrinkle height" not in table.split("## Paired comparisons", 1)[1].split("\n\n", 2)[-1]
    assert "mword hard seed 10: RuntimeError: boom" in table and "/s/h: 0 steps" in table
    assert (tmp_path / "coverage.png").stat().st_size > 10_000


def test_every_human_trial_pairs_side_by_side_first_then_from_the_same_start_and_no_repeat_overwrites():
    bench = [trial("mword", "easy", s, [0.7, 0.9]) for s in (0, 1, 2)]
    humans = [
        trial("human", "easy", 0, [0.7, 0.8], source="console", pair="p1", session="/c/2026-01-human"),
        trial("mword", "easy", 0, [0.7, 0.85], source="console", pair="p1", session="/c/2026-01-mword"),
        trial("human", "easy", 1, [0.7, 0.75], source="console", session="/c/2026-01-h1"),
        trial("human", "easy", 1, [0.7, 0.95], source="console", session="/c/2026-02-h1"),
    ]
    pairs = human_pairs(bench + humans, "mword", "easy")
    assert [(p.session, h.session) for p, h in pairs] == [  # in the human sessions' order
        ("/s/bench-mword-easy-1", "/c/2026-01-h1"),  # both repeats of seed 1 count
        ("/c/2026-01-mword", "/c/2026-01-human"),  # the console's own mWORD arm, not the bench trial
        ("/s/bench-mword-easy-1", "/c/2026-02-h1"),
    ]
    comparison = compare(bench + humans, "mword", "human", "easy")
    assert comparison is not None and comparison.seeds == (1, 0, 1)
    assert comparison.difference.difference.mean == pytest.approx((0.05 + 0.15 - 0.05) / 3)


def test_on_hardware_a_human_pairs_only_with_the_same_cloth_and_replicate_and_its_participant_first():
    def robot(policy, cloth, replicate, rc, participant=None):
        name = f"/r/{policy}-{cloth}-{replicate}-{participant}"
        return trial(
            policy,
            "easy",
            None,
            [0.7, rc],
            "console",
            session=name,
            cloth=cloth,
            replicate=replicate,
            participant=participant,
        )

    mword = [
        robot("mword", "towel", 1, 0.9, "A"),
        robot("mword", "towel", 1, 0.8, "B"),
        robot("mword", "towel", 2, 0.85),
    ]
    humans = [
        robot("human", "towel", 1, 0.95, "B"),
        robot("human", "towel", 3, 0.9, "B"),
        robot("human", "denim", 1, 0.9),
    ]
    pairs = pair_arms(humans, mword)
    assert [(p.session, h.session) for p, h in pairs] == [("/r/mword-towel-1-B", "/r/human-towel-1-B")]
    assert {r.setting for r in humans} == {"easy · cloth towel", "easy · cloth denim"}
    sim = trial("human", "easy", 4, [0.7, 0.9], replicate=2)
    assert pair_arms([sim], [trial("mword", "easy", 4, [0.7, 0.8])])  # a seeded state has no replicate


def test_the_report_does_not_depend_on_the_order_trials_finished_in(tmp_path):
    results = synthetic_bench()
    shuffled = [results[i] for i in np.random.default_rng(5).permutation(len(results))]
    tables = []
    for name, order in (("a", results), ("b", shuffled)):
        (tmp_path / name).mkdir()
        write_reports(
            BenchReport(
                ("mword", "random"), ("easy", "hard"), tuple(range(10)), 8, 0.99, "random", tuple(order)
            ),
            tmp_path / name,
        )
        tables.append((tmp_path / name / "results.md").read_text())
    assert tables[0] == tables[1]


def test_holm_adjusts_step_down_and_keeps_the_order():
    from app.evaluation.stats import holm

    assert holm([0.01, 0.04, 0.03]) == pytest.approx((0.03, 0.06, 0.06))
    assert holm([0.5, 0.001]) == pytest.approx((0.5, 0.002))
    assert holm([0.04, 0.03]) == pytest.approx((0.06, 0.06))  # monotone: never below an earlier one
    assert holm([0.9, 0.8]) == (1.0, 1.0)  # capped at 1
    assert holm([]) == ()


def test_a_refused_trial_is_a_failure_in_the_criterion_curve_not_censored():
    from app.evaluation.analysis import summarize

    reached = [trial("a", "easy", s, [0.8, 0.9, 0.995], stop=StopCode.FLAT) for s in range(2)]
    refused = [trial("a", "easy", s, [0.8, 0.85], stop=StopCode.REFUSED) for s in (2, 3)]
    estopped = [trial("b", "easy", s, [0.8, 0.9, 0.995], stop=StopCode.FLAT) for s in range(2)]
    estopped += [trial("b", "easy", s, [0.8, 0.85], stop=StopCode.ESTOP) for s in (2, 3)]
    curve = summarize(reached + refused, "a", "easy", budget=8).to_criterion
    assert curve.reached_by[-1] == pytest.approx(0.5)  # 2 of 4 ever reach it
    censored = summarize(estopped, "b", "easy", budget=8).to_criterion
    assert censored.reached_by[-1] == pytest.approx(1.0)  # stopped from outside at step 1: censored


def test_failed_trials_are_named_in_the_comparison_and_holm_judges_the_verdict():
    results = [trial("a", "easy", s, [0.8, 0.99 + 0.001 * s]) for s in range(6)]
    results += [trial("b", "easy", s, [0.8, 0.9]) for s in range(6) if s != 4]
    found = comparisons(results, ("a", "b"), ("easy",), "b", failed=[("b", "easy", 4), ("a", "hard", 1)])
    (comparison,) = found
    assert comparison.seeds == (0, 1, 2, 3, 5) and comparison.failed == ("seed 4: b failed",)
    assert comparison.p == comparison.difference.p_value  # a family of one: Holm changes nothing
    assert "1 seed(s) unpaired because a trial failed" in comparison.verdict()


def test_the_success_interval_is_wilsons_score_interval():
    """Wilson's closed form at 3 of 10: (p̂ + z²/2n ± z·√(p̂(1−p̂)/n + z²/4n²)) / (1 + z²/n) with
    z = 1.96 gives 0.108–0.603; Clopper–Pearson's exact interval would be 0.067–0.652."""
    k, n, z = 3, 10, 1.959963984540054
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    ci = success_rate(k, n).ci
    assert (ci.low, ci.high) == (
        pytest.approx(centre - half, abs=1e-9),
        pytest.approx(centre + half, abs=1e-9),
    )


def test_the_headline_asks_mword_against_the_baseline_and_each_ablation(tmp_path):
    rows = [trial("mword", "easy", s, [0.8, 0.99 + 0.0005 * s]) for s in range(8)]
    rows += [trial("outward-random", "easy", s, [0.8, 0.9]) for s in range(8)]
    rows += [trial("mword-radial", "easy", s, [0.8, 0.95]) for s in range(8)]
    report = BenchReport(
        ("mword", "mword-radial", "outward-random"), ("easy",), tuple(range(8)), 8, 0.99, "outward-random",
        tuple(rows), (), (),
    )  # fmt: skip
    write_reports(report, tmp_path, plot=False)
    table = (tmp_path / "results.md").read_text(encoding="utf-8")
    headline = table.split("## Headline", 1)[1].split("\n## ", 1)[0]
    assert "**mWORD against outward-random** (easy) mword beats outward-random" in headline
    assert "**mWORD against mword-radial, which takes away the Gabor direction" in headline
    assert "mword beats mword-radial" in headline and "Holm" in headline
    assert "development seeds" in table  # seeds 0–7 are named as the development set


def test_the_wrinkle_height_is_compared_lower_is_better_beside_rc():
    rows = []
    for s in range(8):
        flat = dataclasses.replace(trial("mword", "easy", s, [0.8, 0.99]), final_height_rms_mm=2.0 + 0.01 * s)
        rough = dataclasses.replace(trial("outward-random", "easy", s, [0.8, 0.99]), final_height_rms_mm=6.0)
        rows += [flat, rough]
    found = comparisons(rows, ("mword", "outward-random"), ("easy",), "outward-random")
    by_metric = {c.metric.name: c for c in found}
    assert by_metric["rC"].difference.difference.mean == pytest.approx(0.0)
    height = by_metric["wrinkle height"]
    assert height.difference.difference.mean == pytest.approx(4.0 - 0.035)  # b − a: mm flatter
    assert (
        height.difference.wins == 8
        and "mword beats outward-random on easy in wrinkle height" in height.verdict()
    )
    assert len(found) == 2 and height.p >= height.difference.p_value  # one Holm family of both


def test_replicates_of_a_seed_are_one_unit_paired_on_their_mean(tmp_path):
    """`--repeats K`: a stochastic policy's K runs on a seed pair with the other arm's one run
    through their mean; counting each replicate as a pair would multiply n by K (and shrink p)."""
    rows = [trial("mword", "easy", s, [0.8, 0.95]) for s in range(4)]
    rows += [
        trial("random", "easy", s, [0.8, rc], replicate=r, session=f"/s/random-{s}-{r}")
        for s in range(4)
        for r, rc in ((1, 0.90), (2, 0.93), (3, 0.99))
    ]
    assert seed_means(rows, "random", "easy", RC) == {s: pytest.approx(0.94) for s in range(4)}
    comparison = compare(rows, "mword", "random", "easy")
    assert comparison is not None and comparison.seeds == (0, 1, 2, 3) and comparison.difference.n == 4
    assert comparison.difference.difference.mean == pytest.approx(0.01)
    report = BenchReport(
        ("mword", "random"), ("easy",), tuple(range(4)), 8, 0.99, "random", tuple(rows), (), (), repeats=3
    )
    write_reports(report, tmp_path, plot=False)
    table = (tmp_path / "results.md").read_text(encoding="utf-8")
    assert "stochastic policies (random) ran K = 3 times" in table
    assert "| random (n=12) |" in table  # the table counts every run


def test_the_plot_draws_the_wrinkle_height_per_step_where_depth_was_measured(tmp_path):
    """coverage.png's middle row: heights per step when the trials carry them; the same trials
    without depth leave that panel saying so, so the two figures must differ."""
    from app.evaluation.report import _per_step, plot_coverage

    assert _per_step([[3.0, 2.0], [4.0, 3.0, 1.0]], 3).tolist() == [[3, 2, 2, 2], [4, 3, 1, 1]]
    plain = [trial("mword", "easy", s, [0.8, 0.9, 0.95]) for s in range(3)]
    measured = [dataclasses.replace(r, heights_mm=(6.0, 4.0 - r.seed, 2.0)) for r in plain]
    images = []
    for name, rows in (("plain", plain), ("measured", measured)):
        report = BenchReport(("mword",), ("easy",), (0, 1, 2), 8, 0.99, "mword", tuple(rows), (), ())
        plot_coverage(report, tmp_path / f"{name}.png")
        images.append((tmp_path / f"{name}.png").read_bytes())
    assert images[0] != images[1]
