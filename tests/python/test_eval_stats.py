"""The evaluation's statistics (crates/unibidex-eval/src/stats.rs) against scipy: the Wilson and
exact (Clopper–Pearson) intervals, the exact McNemar test, Fisher's exact test, Holm's adjustment
and the exact power of the McNemar test, over grids of counts; the Student-t quantiles and
intervals and the Wilcoxon signed-rank test of the per-trial claims, on random samples; then the
intervals and tests in `unibidex eval --json` recomputed with scipy from the counts the JSON
reports."""

import json
import math
import os
import random
import subprocess
from pathlib import Path

import pytest

scipy_stats = pytest.importorskip("scipy.stats")
binomtest = scipy_stats.binomtest
fisher_exact = scipy_stats.fisher_exact
binom = scipy_stats.binom

REPO = Path(__file__).resolve().parents[2]
Z95 = 1.959963984540054


def _bin():
    p = Path(os.environ.get("UNIBIDEX_BIN", REPO / "target/debug/unibidex"))
    p = p if p.is_absolute() else REPO / p
    if not p.exists():
        subprocess.run(["cargo", "build", "-p", "unibidex-cli"], cwd=REPO, check=True)
    return p


def _ask(queries):
    """Answers of the Rust implementation (the `stats` example) to the queries."""
    cmd = ["cargo", "run", "--quiet", "-p", "unibidex-eval", "--example", "stats"]
    out = subprocess.run(cmd, cwd=REPO, input="\n".join(queries) + "\n", capture_output=True,
                         text=True, check=True, timeout=1200)
    lines = out.stdout.splitlines()
    assert len(lines) == len(queries), out.stderr
    return [[float(x) for x in line.split()] for line in lines]


def _wilson(k, n, z=Z95):
    """The Wilson score interval, derived by hand (the quadratic's roots)."""
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return max(0.0, c - h), min(1.0, c + h)


def _holm(ps):
    m = len(ps)
    order = sorted(range(m), key=lambda i: ps[i])
    out = [1.0] * m
    run = 0.0
    for rank, i in enumerate(order):
        run = max(run, min(1.0, (m - rank) * ps[i]))
        out[i] = run
    return out


def _mcnemar(b, c):
    return 1.0 if b + c == 0 else binomtest(b, b + c, 0.5).pvalue


_REJECT = {}


def _rejected(d, alpha=0.05):
    """The discordant splits b of d that scipy's binomial test rejects at alpha."""
    if d not in _REJECT:
        low = [b for b in range(d // 2 + 1) if binomtest(b, d, 0.5).pvalue <= alpha]
        _REJECT[d] = sorted(set(low) | {d - b for b in low})
    return _REJECT[d]


def _power(n, p10, p01, alpha=0.05):
    """Exact power of the exact McNemar test, from scipy's binomial test and distribution."""
    pd = p10 + p01
    share = p10 / pd
    total = 0.0
    for d in range(1, n + 1):
        w = binom.pmf(d, n, pd)
        if w < 1e-16:
            continue
        total += w * sum(binom.pmf(b, d, share) for b in _rejected(d, alpha))
    return total


NS = [1, 2, 3, 5, 10, 17, 40, 100, 160, 200, 1000]


@pytest.fixture(scope="module")
def answers():
    rnd = random.Random(18)
    qs = []
    cases = []
    for n in NS:
        ks = range(n + 1) if n <= 200 else [0, 1, 2, 50, 499, 500, 998, 999, 1000]
        for k in ks:
            qs.append(f"wilson {k} {n}")
            cases.append(("wilson", k, n))
            qs.append(f"exact {k} {n}")
            cases.append(("exact", k, n))
    for b in range(0, 41):
        for c in range(0, 41, 3):
            qs.append(f"mcnemar {b} {c}")
            cases.append(("mcnemar", b, c))
    for _ in range(300):
        n1, n2 = rnd.randint(1, 200), rnd.randint(1, 200)
        a, c = rnd.randint(0, n1), rnd.randint(0, n2)
        qs.append(f"fisher {a} {n1 - a} {c} {n2 - c}")
        cases.append(("fisher", a, n1 - a, c, n2 - c))
    for t in [(36, 4, 31, 9), (25, 15, 24, 16), (0, 5, 0, 7), (40, 0, 40, 0), (1, 0, 0, 1)]:
        qs.append("fisher " + " ".join(map(str, t)))
        cases.append(("fisher",) + t)
    for _ in range(30):
        ps = [rnd.random() ** 3 for _ in range(rnd.randint(1, 12))]
        qs.append("holm " + " ".join(repr(p) for p in ps))
        cases.append(("holm", ps))
    for n, p10, p01 in [(40, 0.15, 0.025), (40, 0.05, 0.025), (160, 0.1, 0.04), (200, 0.08, 0.05),
                        (120, 0.125, 0.05), (17, 0.3, 0.0), (100, 0.03, 0.01)]:
        qs.append(f"power {n} {p10} {p01}")
        cases.append(("power", n, p10, p01))
    return cases, _ask(qs)


def test_intervals_match_scipy_and_the_hand_derived_wilson(answers):
    cases, got = answers
    n_checked = 0
    for case, g in zip(cases, got):
        if case[0] == "wilson":
            _, k, n = case
            lo, hi = _wilson(k, n)
            ci = binomtest(k, n).proportion_ci(method="wilson")
            assert g[0] == pytest.approx(lo, abs=1e-12) and g[1] == pytest.approx(hi, abs=1e-12), case
            assert g[0] == pytest.approx(max(0.0, ci.low), abs=1e-9), case
            assert g[1] == pytest.approx(min(1.0, ci.high), abs=1e-9), case
            n_checked += 1
        elif case[0] == "exact":
            _, k, n = case
            ci = binomtest(k, n).proportion_ci(method="exact")
            assert g[0] == pytest.approx(ci.low, abs=1e-10), case
            assert g[1] == pytest.approx(ci.high, abs=1e-10), case
            n_checked += 1
    assert n_checked > 1000


def test_exact_mcnemar_matches_scipy_binomtest(answers):
    cases, got = answers
    for case, g in zip(cases, got):
        if case[0] == "mcnemar":
            _, b, c = case
            assert g[0] == pytest.approx(_mcnemar(b, c), rel=1e-9, abs=1e-15), case


def test_fisher_matches_scipy(answers):
    cases, got = answers
    for case, g in zip(cases, got):
        if case[0] == "fisher":
            _, a, b, c, d = case
            want = fisher_exact([[a, b], [c, d]]).pvalue
            assert g[0] == pytest.approx(want, rel=1e-7, abs=1e-14), case


def test_holm_matches_a_plain_implementation(answers):
    cases, got = answers
    for case, g in zip(cases, got):
        if case[0] == "holm":
            assert g == pytest.approx(_holm(case[1]), rel=1e-12), case


def test_mcnemar_power_matches_scipy(answers):
    cases, got = answers
    for case, g in zip(cases, got):
        if case[0] == "power":
            _, n, p10, p01 = case
            assert g[0] == pytest.approx(_power(n, p10, p01), rel=1e-8, abs=1e-12), case


def _continuous_cases(rnd):
    """Queries for the t distribution, the mean's t interval and the Wilcoxon test."""
    qs, cases = [], []
    for nu in [1, 2, 3, 5, 9, 10, 29, 39, 99, 199, 999]:
        for p in [0.5, 0.6, 0.9, 0.975, 0.995, 0.025, 1e-4]:
            qs.append(f"tq {p!r} {nu}")
            cases.append(("tq", p, nu))
        for t in [-8.0, -2.5, -0.3, 0.0, 0.7, 1.96, 4.0, 30.0]:
            qs.append(f"tcdf {t!r} {nu}")
            cases.append(("tcdf", t, nu))
    for z in [-3.0, -1.0, 0.0, 0.5, 1.959963984540054, 3.3, 6.0, 9.0]:
        qs.append(f"normsf {z!r}")
        cases.append(("normsf", z))
    for _ in range(60):
        n = rnd.choice([2, 3, 5, 12, 40, 200])
        kind = rnd.random()
        if kind < 0.3:   # skewed with many zeros, like clamp counts or time stalled
            v = [0.0 if rnd.random() < 0.6 else rnd.expovariate(0.01) for _ in range(n)]
        else:
            v = [rnd.gauss(50.0, 12.0) for _ in range(n)]
        qs.append("meanci " + " ".join(repr(x) for x in v))
        cases.append(("meanci", v))
    for _ in range(120):
        n = rnd.choice([1, 3, 6, 10, 25, 50, 51, 120, 200])
        kind = rnd.random()
        if kind < 0.4:   # continuous, no ties or zeros: exact up to 50
            d = [rnd.gauss(0.3, 1.0) for _ in range(n)]
        elif kind < 0.7:  # integer counts: ties and zeros, normal approximation
            d = [float(rnd.randint(-3, 5)) for _ in range(n)]
        else:             # many exact zeros (both controllers identical) plus a few
            d = [0.0 if rnd.random() < 0.7 else rnd.gauss(-0.5, 1.0) for _ in range(n)]
        qs.append("wilcoxon " + " ".join(repr(x) for x in d))
        cases.append(("wilcoxon", d))
    return qs, cases


@pytest.fixture(scope="module")
def continuous():
    qs, cases = _continuous_cases(random.Random(1818))
    return cases, _ask(qs)


def test_t_distribution_and_normal_tail_match_scipy(continuous):
    t, norm = scipy_stats.t, scipy_stats.norm
    cases, got = continuous
    n_checked = 0
    for case, g in zip(cases, got):
        if case[0] == "tq":
            _, p, nu = case
            assert g[0] == pytest.approx(t.ppf(p, nu), rel=1e-10, abs=1e-12), case
            n_checked += 1
        elif case[0] == "tcdf":
            _, x, nu = case
            assert g[0] == pytest.approx(t.cdf(x, nu), rel=1e-10, abs=1e-15), case
            n_checked += 1
        elif case[0] == "normsf":
            assert g[0] == pytest.approx(norm.sf(case[1]), rel=1e-10, abs=1e-300), case
            n_checked += 1
    assert n_checked > 150


def test_mean_t_interval_matches_scipy(continuous):
    import numpy as np
    cases, got = continuous
    n_checked = 0
    for case, g in zip(cases, got):
        if case[0] != "meanci":
            continue
        v = np.array(case[1])
        sem = scipy_stats.sem(v)
        if sem == 0:  # all values equal: scipy gives nan, the interval is the value itself
            lo = hi = v.mean()
        else:
            lo, hi = scipy_stats.t.interval(0.95, len(v) - 1, loc=v.mean(), scale=sem)
        assert g[0] == pytest.approx(v.mean(), rel=1e-12, abs=1e-12), case
        assert g[1] == pytest.approx(lo, rel=1e-9, abs=1e-9), case
        assert g[2] == pytest.approx(hi, rel=1e-9, abs=1e-9), case
        n_checked += 1
    assert n_checked == 60


def test_wilcoxon_matches_scipy(continuous):
    import numpy as np
    cases, got = continuous
    seen = {"exact": 0, "approx": 0}
    for case, g in zip(cases, got):
        if case[0] != "wilcoxon":
            continue
        d = np.array(case[1])
        nz = d[d != 0]
        p, w_plus, n, exact = g[0], g[1], int(g[2]), bool(g[3])
        assert n == len(nz), case
        if n == 0:
            assert p == 1.0
            continue
        ranks = scipy_stats.rankdata(np.abs(nz))
        assert w_plus == pytest.approx(ranks[nz > 0].sum(), abs=1e-9), case
        untied = len(np.unique(np.abs(nz))) == n
        assert exact == (n <= 50 and untied), case
        method = "exact" if exact else "approx"
        want = scipy_stats.wilcoxon(nz, zero_method="wilcox", correction=False, method=method)
        assert p == pytest.approx(want.pvalue, rel=1e-9, abs=1e-15), (case, method)
        seen[method] += 1
    assert seen["exact"] > 20 and seen["approx"] > 20, seen


@pytest.fixture(scope="module")
def eval_json():
    cmd = [str(_bin()), "eval", "--seeds", "3..4", "--trials", "2", "--subtask", "towel-folding",
           "--subtask", "clamp-attachment", "--json", "--no-progress"]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=1200)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout)


def test_eval_json_intervals_and_tests_agree_with_scipy(eval_json):
    doc = eval_json
    assert doc["alpha"] == 0.05 and doc["correction"] == "holm"
    assert doc["seeds"] == [3, 4] and doc["trials"] == 4
    for r in doc["results"]:
        for s in r["subtasks"] + [r["overall"]]:
            k, n = s["successes"], s["trials"]
            lo, hi = _wilson(k, n)
            assert s["ci95"]["lo"] == pytest.approx(lo, abs=1e-6)
            assert s["ci95"]["hi"] == pytest.approx(hi, abs=1e-6)
            ci = binomtest(k, n).proportion_ci(method="exact")
            assert s["ci95_exact"]["lo"] == pytest.approx(ci.low, abs=1e-6)
            assert s["ci95_exact"]["hi"] == pytest.approx(ci.high, abs=1e-6)
    comps = doc["comparisons"]
    # Per modality: each subtask and the overall routine.
    assert len(comps) == 2 * 3
    assert {(c["modality"], c["method"], c["baseline"]) for c in comps} == {
        ("vr", "unibidex", "naive-vr"), ("lf", "unibidex", "naive-lf")}
    for c in comps:
        n = c["trials"]
        assert c["both"] + c["method_only"] + c["baseline_only"] + c["neither"] == n
        assert c["method_successes"] == c["both"] + c["method_only"]
        assert c["baseline_successes"] == c["both"] + c["baseline_only"]
        assert c["mcnemar_p"] == pytest.approx(_mcnemar(c["method_only"], c["baseline_only"]), rel=1e-6)
        ms, bs = c["method_successes"], c["baseline_successes"]
        assert c["fisher_p"] == pytest.approx(fisher_exact([[ms, n - ms], [bs, n - bs]]).pvalue, rel=1e-6)
    holm = _holm([c["mcnemar_p"] for c in comps])
    for c, h in zip(comps, holm):
        assert c["mcnemar_p_holm"] == pytest.approx(h, rel=1e-6)
        assert c["significant"] == (c["mcnemar_p_holm"] <= 0.05)


def test_eval_json_claims_have_intervals_and_holm_corrected_tests(eval_json):
    doc = eval_json
    names = ["jerk_rms", "stalled", "joint_limit_margin", "inter_arm_distance", "overshoot",
             "large_error_events", "position_clamps", "rate_clamps"]
    for r in doc["results"]:
        assert [c["name"] for c in r["claims"]] == names
        for c in r["claims"]:
            assert c["n"] == doc["trials"]
            assert c["ci95"]["lo"] <= c["mean"] + 1e-9 and c["mean"] <= c["ci95"]["hi"] + 1e-9
            assert c["min"] <= c["median"] <= c["max"]
    cc = doc["claim_comparisons"]
    assert len(cc) == 2 * len(names)
    holm = _holm([c["wilcoxon_p"] for c in cc])
    for c, h in zip(cc, holm):
        assert c["wilcoxon_p_holm"] == pytest.approx(h, rel=1e-6)
        assert c["significant"] == (c["wilcoxon_p_holm"] <= 0.05)
        assert c["pairs"] == doc["trials"]
        assert c["difference_mean"] == pytest.approx(c["method_mean"] - c["baseline_mean"], abs=2e-6)
        lo, hi = c["difference_ci95"]["lo"], c["difference_ci95"]["hi"]
        assert lo <= c["difference_mean"] + 1e-9 <= hi + 2e-9
        assert 0 <= c["wilcoxon_n"] <= c["pairs"]
        assert c["favours"] in ({"method", "baseline"} if c["significant"] else {"none"})


def test_eval_json_pools_the_seeds_and_reports_their_spread(eval_json):
    doc = eval_json
    per = doc["per_seed"]
    assert [p["seed"] for p in per] == [3, 4]
    for i, r in enumerate(doc["results"]):
        assert r["overall"]["successes"] == sum(p["results"][i]["overall"]["successes"] for p in per)
        for k, s in enumerate(r["subtasks"]):
            assert s["successes"] == sum(p["results"][i]["subtasks"][k]["successes"] for p in per)
    for sp in doc["spread"]:
        cell = next(i for i, r in enumerate(doc["results"])
                    if (r["modality"], r["controller"]) == (sp["modality"], sp["controller"]))
        rates = []
        for p in per:
            r = p["results"][cell]
            rates.append(r["overall"]["rate"] if sp["subtask"] == "overall"
                         else next(s["rate"] for s in r["subtasks"] if s["name"] == sp["subtask"]))
        mean = sum(rates) / len(rates)
        assert sp["rate_mean"] == pytest.approx(mean, abs=1e-6)
        assert sp["rate_min"] == min(rates) and sp["rate_max"] == max(rates)
